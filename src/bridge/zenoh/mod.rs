//! Frames between hosts over Zenoh: `bridge zenoh` runs beside a host's services and
//! forwards chosen topics both ways between its iceoryx2 services (a gateway's, or
//! per-subject ones) and the Zenoh key expressions
//! `ergostream/<site>/<subject>/<topic>/<sender>` (the sender: the bridge's
//! authenticated name; none for a bridge without one).
//!
//! - Export (iceoryx2 → Zenoh): one thread per topic waits on the local service and puts
//!   each frame on its subject's key (one declared publisher per subject, congestion
//!   control `Block`: a slow link holds the sender back instead of dropping), with the
//!   encoding naming the type and `FORMAT_VERSION` ([`payload`]) and a per-key hop sequence.
//!   Frames put while no remote subscriber matches a key are counted as undelivered.
//! - Import (Zenoh → iceoryx2): one thread per topic takes the frames of every subject of
//!   the site, refuses those whose sender may not publish their subject or topic
//!   (`[[peers]]`, [`trust`]: counted per peer and subject, logged once per pair) and any
//!   whose type, format version, size or subject does not match (logged with both
//!   names, never misread), counts gaps ([`gaps`]) and publishes them: on a gateway, all
//!   frames waiting at once go out as one slice.
//! - A peer that goes away is reconnected to by Zenoh (connect endpoints are retried,
//!   [`config::RETRY_INIT_MS`]); frames put meanwhile are the ones lost.
//!
//! Security ([`config`], [`trust`]): without user/password authentication (a users file
//! naming at least one peer) or mutual TLS the bridge listens on the loopback only;
//! without its own credentials it connects on the loopback only; scouting is off unless
//! asked for with credentials. Peers that connect and leave are logged (Zenoh gives no
//! hook for the peers it refuses at the handshake: it logs them itself, see
//! docs/streaming.md, "Security").
//!
//! Zenoh copies every frame into its own buffer (one allocation per put and per
//! received sample, inside Zenoh); the bridge's own path allocates nothing per frame.

pub mod config;
pub mod gaps;
pub mod payload;
pub mod trust;

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ::zenoh::handlers::FifoChannel;
use ::zenoh::pubsub::Publisher;
use ::zenoh::qos::CongestionControl;
use ::zenoh::sample::{Locality, Sample};
use ::zenoh::{Session, Wait};
use ahash::AHashMap;
use ergostream_proto::{
    AlertEvent, Control, CumulativeLoad, HandLoad, ImuFrame, JointFrame, LiftEvent, LoadFrame, ScoreFrame,
    Topic, TruthFrame,
};
use iceoryx2::prelude::*;

pub use config::{Local, ZenohBridgeConfig, ZenohConfigError};
use ergostream_proto::Message;
use gaps::{Arrival, Gaps, StreamCounts};
use payload::Refusal;
use trust::{ForbiddenFrames, Senders};

use crate::ipc::{
    GatewayPublisher, GatewaySubscriber, IpcError, IpcFrameError, IpcSettings, IpcSetupError,
    StreamPublisher, StreamSubscriber, GATEWAY_MAX_SLICE,
};

/// How often the counters are logged.
pub const STATUS_EVERY: Duration = Duration::from_secs(10);
/// Longest a thread waits before it looks at the stop request.
const WAIT: Duration = Duration::from_millis(100);
/// Samples Zenoh queues for an import thread; when full, Zenoh's receiving task waits
/// (the link slows down instead of losing frames).
pub const IMPORT_QUEUE: usize = 16_384;
/// Least time between two log lines about refused frames of one topic.
const REFUSAL_LOG_EVERY: Duration = Duration::from_secs(10);
/// How often the connected peers are looked at.
const PEERS_EVERY: Duration = Duration::from_millis(500);

/// Why the bridge stopped (refused frames never stop it).
#[derive(Debug, thiserror::Error)]
pub enum ZenohBridgeError {
    #[error("opening the Zenoh session")]
    Open(#[source] ::zenoh::Error),
    #[error("declaring the Zenoh {what} of `{key}`")]
    Declare {
        what: &'static str,
        key: String,
        #[source]
        source: ::zenoh::Error,
    },
    #[error("putting on `{key}`")]
    Put {
        key: String,
        #[source]
        source: ::zenoh::Error,
    },
    #[error("receiving from Zenoh: the subscriber of `{0}` was closed")]
    Closed(String),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("the thread of topic {0} panicked")]
    Panicked(&'static str),
}

/// Counters of one exported topic.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct ExportCounts {
    pub topic: &'static str,
    pub subjects: usize,
    /// Frames put on Zenoh.
    pub frames: u64,
    /// Frames put while no remote subscriber matched their key (lost by design: a
    /// receiver that is down).
    pub undelivered: u64,
    /// Frames missing in the sequence of the local stream (lost before this bridge).
    pub upstream_lost: u64,
}

/// Counters of one imported topic.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct ImportCounts {
    pub topic: &'static str,
    pub subjects: usize,
    #[serde(flatten)]
    pub counts: StreamCounts,
    /// Frames refused (type, format version, size, subject, key or hop sequence).
    pub refused: u64,
    /// Frames refused because their sender may not publish their subject or topic
    /// (`[[peers]]`).
    pub forbidden: u64,
    /// The same per peer and subject (the first [`trust::MAX_TRACKED`] pairs).
    pub forbidden_frames: Vec<ForbiddenFrames>,
    /// Frames of subjects this host does not carry, dropped.
    pub ignored: u64,
}

/// What the bridge did, returned when it stops.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct ZenohSummary {
    pub site: String,
    pub exported: Vec<ExportCounts>,
    pub imported: Vec<ImportCounts>,
}

/// What every forwarding thread shares.
struct Shared<'a> {
    config: &'a ZenohBridgeConfig,
    settings: &'a IpcSettings,
    session: &'a Session,
    stop: &'a AtomicBool,
    /// Set when a thread failed: the others stop too.
    failed: AtomicBool,
    /// Threads whose ports are up.
    ready: AtomicUsize,
}

impl Shared<'_> {
    fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed) || self.failed.load(Ordering::Relaxed)
    }

    fn node(&self, role: &str, topic: Topic) -> Result<Node<ipc::Service>, IpcSetupError> {
        self.settings.node(&format!(
            "ergostream-zenoh-{role}-{}-{}",
            topic.name(),
            std::process::id()
        ))
    }
}

/// Runs the bridge until `stop`; calls `ready` with the Zenoh session id once every
/// topic's ports are up.
pub fn run(
    config: &ZenohBridgeConfig,
    settings: &IpcSettings,
    stop: &AtomicBool,
    ready: impl FnOnce(&str),
) -> Result<ZenohSummary, ZenohBridgeError> {
    if let Local::Subjects(s) = &config.local {
        crate::ipc::reserve_open_files(s.len(), (config.export.len() + config.import.len()) as u64)?;
    }
    let session = ::zenoh::open(config.zenoh.clone())
        .wait()
        .map_err(ZenohBridgeError::Open)?;
    let shared = Shared {
        config,
        settings,
        session: &session,
        stop,
        failed: AtomicBool::new(false),
        ready: AtomicUsize::new(0),
    };
    let threads = config.export.len() + config.import.len();
    let result = std::thread::scope(|scope| {
        let shared = &shared;
        let exports: Vec<_> = config
            .export
            .iter()
            .map(|&t| (t, scope.spawn(move || guard(shared, export_topic(shared, t)))))
            .collect();
        let imports: Vec<_> = config
            .import
            .iter()
            .map(|&t| (t, scope.spawn(move || guard(shared, import_topic(shared, t)))))
            .collect();
        let watcher = scope.spawn(move || watch_peers(shared));
        while shared.ready.load(Ordering::Relaxed) < threads && !shared.stopping() {
            std::thread::sleep(Duration::from_millis(10));
        }
        for note in &config.notes {
            tracing::warn!("{note}");
        }
        if !shared.stopping() {
            ready(&session.zid().to_string());
        }
        let mut summary = ZenohSummary {
            site: config.site.clone(),
            ..Default::default()
        };
        for (t, h) in exports {
            summary
                .exported
                .push(h.join().map_err(|_| ZenohBridgeError::Panicked(t.name()))??);
        }
        for (t, h) in imports {
            summary
                .imported
                .push(h.join().map_err(|_| ZenohBridgeError::Panicked(t.name()))??);
        }
        watcher.join().map_err(|_| ZenohBridgeError::Panicked("peers"))?;
        Ok(summary)
    });
    if let Err(e) = session.close().wait() {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    result
}

/// Logs every peer (or router) that connects and goes away, by Zenoh id, until the
/// stop. Peers refused at the handshake never appear: Zenoh has no hook for them (it
/// logs the reason itself, without the peer's address: user/password refusals at
/// debug level, certificate refusals as warnings) and its transport events, with the
/// peer's user or certificate name, are behind its `unstable` feature; a peer's name
/// shows with its first frame ([`trust::Senders`]).
fn watch_peers(shared: &Shared<'_>) {
    let mut known: Vec<String> = Vec::new();
    while !shared.stopping() {
        let info = shared.session.info();
        let mut now: Vec<String> = info
            .peers_zid()
            .wait()
            .chain(info.routers_zid().wait())
            .map(|z| z.to_string())
            .collect();
        now.sort();
        now.dedup();
        for z in now.iter().filter(|z| !known.contains(z)) {
            tracing::info!("Zenoh peer {z} connected ({} connected)", now.len());
        }
        for z in known.iter().filter(|z| !now.contains(z)) {
            tracing::info!("Zenoh peer {z} went away ({} connected)", now.len());
        }
        known = now;
        let until = Instant::now() + PEERS_EVERY;
        while Instant::now() < until && !shared.stopping() {
            std::thread::sleep(WAIT);
        }
    }
}

/// Marks the bridge failed when a thread ends with an error.
fn guard<T>(shared: &Shared<'_>, r: Result<T, ZenohBridgeError>) -> Result<T, ZenohBridgeError> {
    if r.is_err() {
        shared.failed.store(true, Ordering::Relaxed);
    }
    r
}

fn export_topic(shared: &Shared<'_>, topic: Topic) -> Result<ExportCounts, ZenohBridgeError> {
    match topic {
        Topic::Imu => export::<ImuFrame>(shared),
        Topic::Truth => export::<TruthFrame>(shared),
        Topic::Joints => export::<JointFrame>(shared),
        Topic::Loads => export::<LoadFrame>(shared),
        Topic::Alerts => export::<AlertEvent>(shared),
        Topic::Cumulative => export::<CumulativeLoad>(shared),
        Topic::HandLoad => export::<HandLoad>(shared),
        Topic::Control => export::<Control>(shared),
        Topic::Scores => export::<ScoreFrame>(shared),
        Topic::Lifts => export::<LiftEvent>(shared),
    }
}

fn import_topic(shared: &Shared<'_>, topic: Topic) -> Result<ImportCounts, ZenohBridgeError> {
    match topic {
        Topic::Imu => import::<ImuFrame>(shared),
        Topic::Truth => import::<TruthFrame>(shared),
        Topic::Joints => import::<JointFrame>(shared),
        Topic::Loads => import::<LoadFrame>(shared),
        Topic::Alerts => import::<AlertEvent>(shared),
        Topic::Cumulative => import::<CumulativeLoad>(shared),
        Topic::HandLoad => import::<HandLoad>(shared),
        Topic::Control => import::<Control>(shared),
        Topic::Scores => import::<ScoreFrame>(shared),
        Topic::Lifts => import::<LiftEvent>(shared),
    }
}

/// One subject's key on the sending side.
struct KeyPublisher {
    key: String,
    /// Before the publisher: dropped first.
    _listener: ::zenoh::matching::MatchingListener<()>,
    publisher: Publisher<'static>,
    /// Whether a remote subscriber matches the key (kept by Zenoh's matching listener).
    matching: Arc<AtomicBool>,
    hop: u64,
    last_sequence: Option<u64>,
}

/// The sending side of one topic: a publisher per subject, made at its first frame.
struct Outgoing<'a, T: Message> {
    shared: &'a Shared<'a>,
    publishers: AHashMap<u32, KeyPublisher>,
    counts: ExportCounts,
    _type: std::marker::PhantomData<T>,
}

impl<'a, T: Message> Outgoing<'a, T> {
    fn new(shared: &'a Shared<'a>) -> Self {
        Outgoing {
            shared,
            publishers: AHashMap::new(),
            counts: ExportCounts {
                topic: T::TOPIC.name(),
                ..Default::default()
            },
            _type: std::marker::PhantomData,
        }
    }

    fn declare(&mut self, subject: u32) -> Result<&mut KeyPublisher, ZenohBridgeError> {
        if !self.publishers.contains_key(&subject) {
            let key = self.shared.config.key(subject, T::TOPIC);
            let declare = |what, source| ZenohBridgeError::Declare {
                what,
                key: key.clone(),
                source,
            };
            let publisher = self
                .shared
                .session
                .declare_publisher(key.clone())
                .encoding(payload::encoding::<T>())
                .congestion_control(CongestionControl::Block)
                .allowed_destination(Locality::Remote)
                .wait()
                .map_err(|e| declare("publisher", e))?;
            let matching = Arc::new(AtomicBool::new(
                publisher
                    .matching_status()
                    .wait()
                    .map_err(|e| declare("matching status", e))?
                    .matching(),
            ));
            let flag = matching.clone();
            let listener = publisher
                .matching_listener()
                .callback(move |status| flag.store(status.matching(), Ordering::Relaxed))
                .wait()
                .map_err(|e| declare("matching listener", e))?;
            self.publishers.insert(
                subject,
                KeyPublisher {
                    key,
                    publisher,
                    matching,
                    _listener: listener,
                    hop: 0,
                    last_sequence: None,
                },
            );
            self.counts.subjects = self.publishers.len();
        }
        Ok(self.publishers.get_mut(&subject).expect("declared above"))
    }

    fn forward(&mut self, value: &T) -> Result<(), ZenohBridgeError> {
        let subject = value.subject();
        if !self.shared.config.local.carries(subject) {
            return Ok(());
        }
        let p = self.declare(subject)?;
        let mut upstream_lost = 0;
        if let (Some(last), Some(seq)) = (p.last_sequence, value.sequence()) {
            if seq > last + 1 {
                upstream_lost = seq - last - 1;
            }
        }
        p.last_sequence = value.sequence().or(p.last_sequence);
        let undelivered = !p.matching.load(Ordering::Relaxed);
        p.publisher
            .put(payload::as_bytes(value))
            .attachment(p.hop.to_le_bytes())
            .wait()
            .map_err(|source| ZenohBridgeError::Put {
                key: p.key.clone(),
                source,
            })?;
        p.hop += 1;
        self.counts.frames += 1;
        self.counts.undelivered += u64::from(undelivered);
        self.counts.upstream_lost += upstream_lost;
        Ok(())
    }

    /// Subjects whose key has no remote subscriber.
    fn unmatched(&self) -> usize {
        self.publishers
            .values()
            .filter(|p| !p.matching.load(Ordering::Relaxed))
            .count()
    }
}

/// Logs the export counters every [`STATUS_EVERY`] and when the number of keys
/// without a receiver changes.
struct ExportStatus {
    next: Instant,
    /// Keys without a receiver at the last look (`None` before the first).
    unmatched: Option<usize>,
}

impl ExportStatus {
    fn new() -> Self {
        ExportStatus {
            next: Instant::now() + STATUS_EVERY,
            unmatched: None,
        }
    }

    fn tick<T: Message>(&mut self, out: &Outgoing<'_, T>) {
        let unmatched = out.unmatched();
        if Some(unmatched) != self.unmatched {
            if unmatched > 0 {
                tracing::warn!(
                    "{} out: {unmatched} of {} subjects have no receiver; their frames are not delivered",
                    T::TOPIC.name(),
                    out.publishers.len()
                );
            } else {
                tracing::info!(
                    "{} out: every subject has a receiver ({} frames undelivered so far)",
                    T::TOPIC.name(),
                    out.counts.undelivered
                );
            }
            self.unmatched = Some(unmatched);
        }
        if Instant::now() >= self.next {
            self.next += STATUS_EVERY;
            let c = &out.counts;
            tracing::info!(
                "{} out: {} subjects, {} frames, {} undelivered, {} lost before the bridge",
                c.topic,
                c.subjects,
                c.frames,
                c.undelivered,
                c.upstream_lost
            );
        }
    }
}

fn waitset() -> Result<WaitSet<ipc::Service>, IpcSetupError> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(IpcSetupError::WaitSet)
}

fn wait_once(ws: &WaitSet<ipc::Service>) -> Result<(), IpcFrameError> {
    ws.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, WAIT)
        .map(drop)
        .map_err(IpcFrameError::Wait)
}

fn export<T: Message>(shared: &Shared<'_>) -> Result<ExportCounts, ZenohBridgeError> {
    let node = shared.node("out", T::TOPIC)?;
    let ws = waitset()?;
    let mut out = Outgoing::<T>::new(shared);
    let mut status = ExportStatus::new();
    match &shared.config.local {
        Local::Gateway { name, subjects } => {
            let sub = GatewaySubscriber::<T>::new(&node, T::TOPIC, name)?;
            let _guard = ws
                .attach_notification(&sub.listener)
                .map_err(IpcSetupError::Attach)?;
            for &s in subjects {
                out.declare(s)?;
            }
            shared.ready.fetch_add(1, Ordering::Relaxed);
            while !shared.stopping() {
                wait_once(&ws)?;
                // Every waiting slice after each wake, the timeout's too.
                sub.drain_events();
                while let Some(slice) = sub.receive()? {
                    for v in slice.values() {
                        out.forward(v)?;
                    }
                }
                status.tick(&out);
            }
        }
        Local::Subjects(subjects) => {
            let subs = subjects
                .iter()
                .map(|&s| StreamSubscriber::<T>::new(&node, T::TOPIC, s))
                .collect::<Result<Vec<_>, _>>()?;
            let _guards = subs
                .iter()
                .map(|s| ws.attach_notification(&s.listener))
                .collect::<Result<Vec<_>, _>>()
                .map_err(IpcSetupError::Attach)?;
            for &s in subjects {
                out.declare(s)?;
            }
            shared.ready.fetch_add(1, Ordering::Relaxed);
            while !shared.stopping() {
                wait_once(&ws)?;
                for s in &subs {
                    s.drain_events();
                    while let Some(v) = s.receive()? {
                        out.forward(&v)?;
                    }
                }
                status.tick(&out);
            }
        }
    }
    Ok(out.counts)
}

/// The local side of an imported topic.
enum Sink<T: Message> {
    Gateway {
        publisher: Box<GatewayPublisher<T>>,
        batch: Vec<T>,
    },
    Subjects(AHashMap<u32, StreamPublisher<T>>),
}

/// The receiving side of one topic.
struct Incoming<'a, T: Message> {
    encoding: ::zenoh::bytes::Encoding,
    senders: Senders<'a>,
    gaps: Gaps,
    refused: u64,
    ignored: u64,
    last_refusal_log: Option<Instant>,
    _type: std::marker::PhantomData<T>,
}

impl<T: Message> Incoming<'_, T> {
    /// The frame `sample` carries, checked; logs gaps and refusals.
    fn accept(&mut self, sample: &Sample, local: &Local) -> Option<T> {
        // Who sent it first: a frame its sender may not publish is not even read.
        if let Ok(key) = payload::key_parts(sample.key_expr().as_str()) {
            if let Some(subject) = key.subject {
                if !self.senders.admit(key.sender, subject) {
                    return None;
                }
            }
        }
        match self.check(sample) {
            Ok((v, _)) if !local.carries(v.subject()) => {
                self.ignored += 1;
                None
            }
            Ok((v, hop)) => {
                match self.gaps.observe(v.subject(), hop, v.sequence()) {
                    Arrival::LinkGap { lost } => tracing::warn!(
                        "{} in: subject {}: {lost} frames lost on the Zenoh link (hop sequence {hop})",
                        T::TOPIC.name(),
                        v.subject()
                    ),
                    Arrival::SenderRestart => tracing::info!(
                        "{} in: subject {}: the sending bridge started again",
                        T::TOPIC.name(),
                        v.subject()
                    ),
                    Arrival::First => tracing::debug!(
                        "{} in: subject {}: first frame, hop sequence {hop}",
                        T::TOPIC.name(),
                        v.subject()
                    ),
                    Arrival::InOrder => {}
                }
                Some(v)
            }
            Err(refusal) => {
                self.refused += 1;
                let due = self
                    .last_refusal_log
                    .is_none_or(|t| t.elapsed() >= REFUSAL_LOG_EVERY);
                if due {
                    self.last_refusal_log = Some(Instant::now());
                    tracing::error!(
                        "{} in: refused a frame on `{}`: {refusal} ({} refused so far)",
                        T::TOPIC.name(),
                        sample.key_expr().as_str(),
                        self.refused
                    );
                }
                None
            }
        }
    }

    fn check(&self, sample: &Sample) -> Result<(T, u64), Refusal> {
        payload::check_encoding(sample.encoding(), &self.encoding)?;
        let value = payload::from_bytes::<T>(&sample.payload().to_bytes())?;
        let hop = payload::hop_sequence(sample.attachment().map(|a| a.to_bytes()).as_deref())?;
        let key = payload::key_parts(sample.key_expr().as_str())?.subject;
        if key != Some(value.subject()) {
            return Err(Refusal::Subject {
                key: key.unwrap_or(u32::MAX),
                frame: value.subject(),
            });
        }
        Ok((value, hop))
    }

    fn counts(&self) -> ImportCounts {
        ImportCounts {
            topic: T::TOPIC.name(),
            subjects: self.gaps.subjects(),
            counts: self.gaps.total(),
            refused: self.refused,
            forbidden: self.senders.forbidden(),
            forbidden_frames: self.senders.forbidden_frames(),
            ignored: self.ignored,
        }
    }
}

fn import<T: Message>(shared: &Shared<'_>) -> Result<ImportCounts, ZenohBridgeError> {
    let node = shared.node("in", T::TOPIC)?;
    let key = shared.config.key_all(T::TOPIC);
    let subscriber = shared
        .session
        .declare_subscriber(key.clone())
        .allowed_origin(Locality::Remote)
        .with(FifoChannel::new(IMPORT_QUEUE))
        .wait()
        .map_err(|source| ZenohBridgeError::Declare {
            what: "subscriber",
            key: key.clone(),
            source,
        })?;
    let local = &shared.config.local;
    let mut sink = match local {
        Local::Gateway { name, .. } => Sink::Gateway {
            publisher: Box::new(GatewayPublisher::<T>::new(&node, T::TOPIC, name)?),
            batch: Vec::with_capacity(GATEWAY_MAX_SLICE),
        },
        Local::Subjects(subjects) => Sink::Subjects(
            subjects
                .iter()
                .map(|&s| StreamPublisher::<T>::new(&node, T::TOPIC, s).map(|p| (s, p)))
                .collect::<Result<_, _>>()?,
        ),
    };
    let mut incoming = Incoming::<T> {
        encoding: payload::encoding::<T>(),
        senders: Senders::new(T::TOPIC, shared.config.grants.as_ref()),
        gaps: Gaps::default(),
        refused: 0,
        ignored: 0,
        last_refusal_log: None,
        _type: std::marker::PhantomData,
    };
    shared.ready.fetch_add(1, Ordering::Relaxed);
    let closed = || ZenohBridgeError::Closed(key.clone());
    let mut next_status = Instant::now() + STATUS_EVERY;
    while !shared.stopping() {
        let mut next = subscriber.recv_timeout(WAIT).map_err(|_| closed())?;
        // Everything waiting now goes out together (one slice on a gateway).
        while let Some(sample) = next.take() {
            if let Some(v) = incoming.accept(&sample, local) {
                match &mut sink {
                    Sink::Gateway { publisher, batch } => {
                        batch.push(v);
                        if batch.len() == GATEWAY_MAX_SLICE {
                            publisher.send(batch)?;
                            batch.clear();
                        }
                    }
                    Sink::Subjects(publishers) => {
                        if let Some(p) = publishers.get(&v.subject()) {
                            p.send(&v)?;
                        }
                    }
                }
            }
            next = subscriber.try_recv().map_err(|_| closed())?;
        }
        if let Sink::Gateway { publisher, batch } = &mut sink {
            publisher.send(batch)?;
            batch.clear();
        }
        if Instant::now() >= next_status {
            next_status += STATUS_EVERY;
            let c = incoming.counts();
            tracing::info!(
                "{} in: {} subjects, {} frames, {} lost on the link, {} missing in the sequence, {} refused, \
                 {} forbidden",
                c.topic,
                c.subjects,
                c.counts.received,
                c.counts.link_lost,
                c.counts.sequence_lost,
                c.refused,
                c.forbidden
            );
        }
    }
    Ok(incoming.counts())
}

crate::ipc::ipc_error_from!(ZenohBridgeError);
