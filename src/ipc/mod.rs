//! iceoryx2 plumbing: configuration, service names and quality of service, and the
//! publisher/subscriber pairs every stage uses (a publish-subscribe service plus an
//! event service, so receivers block on a WaitSet instead of polling).

mod gateway;
mod node_ids;

use std::cell::Cell;
use std::fmt::Debug;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use ergostream_proto::Topic;
use iceoryx2::config::ConfigCreationError;
use iceoryx2::node::{NodeCreationFailure, NodeWaitFailure};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::header::payload_header::PayloadHeader;
use iceoryx2::service::service_name::ServiceNameError;
use iceoryx2::waitset::{WaitSetAttachmentError, WaitSetCreateError, WaitSetRunError};

pub use gateway::{
    gateway_publishers, GatewayPublisher, GatewaySubscriber, Slice, GATEWAY_BUFFER_SLICES,
    GATEWAY_MAX_PUBLISHERS, GATEWAY_MAX_SLICE, GATEWAY_MAX_SUBSCRIBERS,
};

/// Environment variable overriding the shared-memory name prefix.
pub const PREFIX_ENV: &str = "ERGOSTREAM_IPC_PREFIX";
/// Default prefix of every iceoryx2 file and shared-memory segment.
pub const DEFAULT_PREFIX: &str = "ergostream_";
/// Event id a publisher's notifier sends after each sample.
pub const SAMPLE_EVENT: usize = 1;
/// Event id listeners receive when a notifier's node died.
pub const DEAD_EVENT: usize = 3;

/// Quality of service for 100 Hz streams with bursty readers: a subscriber may stall
/// 0.64 s before the oldest frames are overwritten (safe overflow: a slow reader never
/// blocks the publisher; it sees a sequence gap).
pub const BUFFER_FRAMES: usize = 64;
pub const HISTORY_FRAMES: usize = 50;
/// Publishers per service: a source and a replacement starting while it stops, or
/// several scales and scanners on the hand-load topic.
pub const MAX_PUBLISHERS: usize = 4;
pub const MAX_SUBSCRIBERS: usize = 16;
pub const MAX_NODES: usize = 40;
/// Connections of departed publishers a subscriber keeps to read their last samples:
/// iceoryx2's default (128) makes each subscriber allocate ~470 KB, and a service of a
/// few publishers needs no more than this.
pub const EXPIRED_CONNECTIONS: usize = 8;

/// Setting up iceoryx2: configuration, nodes, services, ports and wait sets; once a
/// stage runs, none of these can happen.
#[derive(Debug, thiserror::Error)]
pub enum IpcSetupError {
    #[error("iceoryx2 configuration {file}: not a usable path")]
    ConfigPath {
        file: PathBuf,
        #[source]
        source: SemanticStringError,
    },
    #[error("iceoryx2 configuration {file}")]
    ConfigFile {
        file: PathBuf,
        #[source]
        source: ConfigCreationError,
    },
    #[error("prefix `{prefix}`: not a usable file name")]
    Prefix {
        prefix: String,
        #[source]
        source: SemanticStringError,
    },
    #[error("node name `{name}`")]
    NodeName {
        name: String,
        #[source]
        source: SemanticStringError,
    },
    #[error(
        "{subjects} subjects need about {needed} open files ({per_subject} each: {FILES_PER_TOPIC} per \
         published topic, a publish-subscribe and an event service), more than this process may \
         open ({limit}): raise the limit (`ulimit -n`, systemd `LimitNOFILE=`) or run several publishers"
    )]
    OpenFiles {
        subjects: usize,
        per_subject: u64,
        needed: u64,
        limit: u64,
    },
    #[error("creating the iceoryx2 node")]
    Node(#[source] NodeCreationFailure),
    #[error(
        "iceoryx2's node-id segment {path} belongs to uid {owner} or is not a regular file, \
         and this user is uid {uid}: another local user made it and could keep this program \
         from starting or hang it; remove it (as its owner or root) or choose another prefix"
    )]
    ForeignSegment { path: PathBuf, owner: u32, uid: u32 },
    #[error("iceoryx2's node-id segment {path}")]
    SegmentInspect {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("service name `{service}`")]
    ServiceName {
        service: String,
        #[source]
        source: ServiceNameError,
    },
    #[error("service `{service}`: opening")]
    OpenStream {
        service: String,
        #[source]
        source: PublishSubscribeOpenOrCreateError,
    },
    #[error("service `{service}`: opening")]
    OpenEvent {
        service: String,
        #[source]
        source: EventOpenOrCreateError,
    },
    #[error("service `{service}`: creating the publisher")]
    Publisher {
        service: String,
        #[source]
        source: PublisherCreateError,
    },
    #[error("service `{service}`: creating the subscriber")]
    Subscriber {
        service: String,
        #[source]
        source: SubscriberCreateError,
    },
    #[error("service `{service}`: creating the notifier")]
    Notifier {
        service: String,
        #[source]
        source: NotifierCreateError,
    },
    #[error("service `{service}`: creating the listener")]
    Listener {
        service: String,
        #[source]
        source: ListenerCreateError,
    },
    #[error("creating the wait set")]
    WaitSet(#[source] WaitSetCreateError),
    #[error("attaching to the wait set")]
    Attach(#[source] WaitSetAttachmentError),
}

/// Moving one message: loaning, sending, notifying, receiving, waiting. The only
/// iceoryx2 errors a running stage handles.
#[derive(Debug, thiserror::Error)]
pub enum IpcFrameError {
    #[error("service `{service}`: loaning a sample")]
    Loan {
        service: String,
        #[source]
        source: LoanError,
    },
    #[error("service `{service}`: sending")]
    Send {
        service: String,
        #[source]
        source: SendError,
    },
    #[error("service `{service}`: notifying")]
    Notify {
        service: String,
        #[source]
        source: NotifierNotifyError,
    },
    #[error("service `{service}`: receiving")]
    Receive {
        service: String,
        #[source]
        source: ReceiveError,
    },
    #[error("waiting")]
    Wait(#[source] WaitSetRunError),
}

/// Either, for an operation that sets up and then runs (a stage's whole life).
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error(transparent)]
    Setup(#[from] IpcSetupError),
    #[error(transparent)]
    Frame(#[from] IpcFrameError),
}

/// Where processes meet: the iceoryx2 configuration (its prefix isolates
/// installations and tests from each other).
#[derive(Debug, Clone)]
pub struct IpcSettings {
    pub config: Config,
    /// Whether iceoryx2 handles SIGINT/SIGTERM for nodes made here (off when the
    /// process handles signals itself).
    pub handle_signals: bool,
}

impl IpcSettings {
    /// From an optional iceoryx2 config file and an optional prefix (else
    /// `$ERGOSTREAM_IPC_PREFIX`, else `ergostream_`).
    pub fn new(config_file: Option<&std::path::Path>, prefix: Option<&str>) -> Result<Self, IpcSetupError> {
        let mut config = match config_file {
            Some(path) => {
                let p = FilePath::new(path.as_os_str().as_encoded_bytes()).map_err(|source| {
                    IpcSetupError::ConfigPath {
                        file: path.into(),
                        source,
                    }
                })?;
                Config::from_file(&p).map_err(|source| IpcSetupError::ConfigFile {
                    file: path.into(),
                    source,
                })?
            }
            None => Config::default(),
        };
        config
            .defaults
            .publish_subscribe
            .subscriber_expired_connection_buffer = EXPIRED_CONNECTIONS;
        let env = std::env::var(PREFIX_ENV).ok();
        let prefix = prefix.map(str::to_string).or(env);
        if let Some(prefix) = prefix.or_else(|| config_file.is_none().then(|| DEFAULT_PREFIX.to_string())) {
            config.global.prefix = FileName::new(prefix.as_bytes())
                .map_err(|source| IpcSetupError::Prefix { prefix, source })?;
        }
        Ok(IpcSettings {
            config,
            handle_signals: true,
        })
    }

    pub fn node(&self, name: &str) -> Result<Node<ipc::Service>, IpcSetupError> {
        let name = NodeName::new(name).map_err(|source| IpcSetupError::NodeName {
            name: name.into(),
            source,
        })?;
        node_ids::check(&self.config)?;
        let create = || {
            NodeBuilder::new()
                .name(&name)
                .config(&self.config)
                .signal_handling_mode(if self.handle_signals {
                    SignalHandlingMode::HandleTerminationRequests
                } else {
                    SignalHandlingMode::Disabled
                })
                .create::<ipc::Service>()
        };
        let node = match create() {
            Err(NodeCreationFailure::UnableToGenerateUniqueNodeId)
                if node_ids::discard_if_ours(&self.config)? =>
            {
                create()
            }
            other => other,
        }
        .map_err(IpcSetupError::Node)?;
        node_ids::seal(&self.config)?;
        Ok(node)
    }
}

fn service_name(name: &str) -> Result<ServiceName, IpcSetupError> {
    ServiceName::new(name).map_err(|source| IpcSetupError::ServiceName {
        service: name.into(),
        source,
    })
}

/// The event service `name`, for at most `notifiers` publishers and `listeners`
/// subscribers.
fn event_service(
    node: &Node<ipc::Service>,
    name: &str,
    notifiers: usize,
    listeners: usize,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcSetupError> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_nodes(MAX_NODES)
        .max_notifiers(notifiers)
        .max_listeners(listeners)
        .notifier_dead_event(EventId::new(DEAD_EVENT))
        .open_or_create()
        .map_err(|source| IpcSetupError::OpenEvent {
            service: name.into(),
            source,
        })
}

fn pubsub_service<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>, IpcSetupError>
{
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .history_size(HISTORY_FRAMES)
        .subscriber_max_buffer_size(BUFFER_FRAMES)
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|source| IpcSetupError::OpenStream {
            service: name.into(),
            source,
        })
}

/// Publishers alive on `topic` of `subject` (a `run` that serves the subject publishes
/// its loads); the service is made if it does not exist yet.
pub fn stream_publishers<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    topic: Topic,
    subject: u32,
) -> Result<usize, IpcSetupError> {
    Ok(pubsub_service::<T>(node, &topic.service_name(subject))?
        .dynamic_config()
        .number_of_publishers())
}

/// Publishes one topic of one subject and wakes its listeners.
pub struct StreamPublisher<T: Debug + ZeroCopySend + Copy + 'static> {
    service: String,
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> StreamPublisher<T> {
    pub fn new(node: &Node<ipc::Service>, topic: Topic, subject: u32) -> Result<Self, IpcSetupError> {
        let service = topic.service_name(subject);
        let publisher = pubsub_service::<T>(node, &service)?
            .publisher_builder()
            .create()
            .map_err(|source| IpcSetupError::Publisher {
                service: service.clone(),
                source,
            })?;
        let notifier = event_service(
            node,
            &topic.event_service_name(subject),
            MAX_PUBLISHERS,
            MAX_SUBSCRIBERS,
        )?
        .notifier_builder()
        .default_event_id(EventId::new(SAMPLE_EVENT))
        .create()
        .map_err(|source| IpcSetupError::Notifier {
            service: service.clone(),
            source,
        })?;
        Ok(StreamPublisher {
            service,
            publisher,
            notifier,
        })
    }

    /// Sends a copy of `value`; returns how many subscribers received it.
    pub fn send(&self, value: &T) -> Result<usize, IpcFrameError> {
        let sent = self
            .publisher
            .send_copy(*value)
            .map_err(|source| IpcFrameError::Send {
                service: self.service.clone(),
                source,
            })?;
        self.notifier.notify().map_err(|source| IpcFrameError::Notify {
            service: self.service.clone(),
            source,
        })?;
        Ok(sent)
    }
}

/// Who published a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Origin {
    /// iceoryx2's system-wide unique id of the publisher port.
    pub publisher: u128,
    /// The publishing process, if iceoryx2 can tell.
    pub pid: Option<i32>,
}

impl Origin {
    fn of(header: &iceoryx2::service::header::publish_subscribe::Header) -> Self {
        Origin {
            publisher: header.publisher_id().value(),
            pid: header.node_id().pid::<ipc::Service>().ok().map(|p| p.value()),
        }
    }
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.pid {
            Some(pid) => write!(f, "pid {pid} (publisher {:x})", self.publisher),
            None => write!(f, "publisher {:x}", self.publisher),
        }
    }
}

/// Receives one topic of one subject.
pub struct StreamSubscriber<T: Debug + ZeroCopySend + Copy + 'static> {
    pub service: String,
    pub subscriber: Subscriber<ipc::Service, T, ()>,
    pub listener: Listener<ipc::Service>,
    /// Who published the value [`Self::receive`] returned last.
    last_origin: Cell<Option<Origin>>,
}

/// What the listener said besides "new samples".
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Events {
    pub samples: bool,
    pub publisher_died: bool,
}

/// A subscriber of a per-subject stream `service`, with the stream's buffer.
fn stream_subscriber<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    service: &str,
) -> Result<Subscriber<ipc::Service, T, ()>, IpcSetupError> {
    pubsub_service::<T>(node, service)?
        .subscriber_builder()
        .buffer_size(BUFFER_FRAMES)
        .create()
        .map_err(|source| IpcSetupError::Subscriber {
            service: service.to_string(),
            source,
        })
}

impl<T: Debug + ZeroCopySend + Copy + 'static> StreamSubscriber<T> {
    pub fn new(node: &Node<ipc::Service>, topic: Topic, subject: u32) -> Result<Self, IpcSetupError> {
        let service = topic.service_name(subject);
        let subscriber = stream_subscriber::<T>(node, &service)?;
        let listener = event_service(
            node,
            &topic.event_service_name(subject),
            MAX_PUBLISHERS,
            MAX_SUBSCRIBERS,
        )?
        .listener_builder()
        .create()
        .map_err(|source| IpcSetupError::Listener {
            service: service.clone(),
            source,
        })?;
        Ok(StreamSubscriber {
            service,
            subscriber,
            listener,
            last_origin: Cell::new(None),
        })
    }

    /// Drains pending events without blocking.
    pub fn drain_events(&self) -> Events {
        let mut ev = Events::default();
        let _ = self.listener.try_wait(|activation| {
            if activation.id == EventId::new(DEAD_EVENT) {
                ev.publisher_died = true;
            } else {
                ev.samples = true;
            }
        });
        ev
    }

    /// The next received value, copied out (the sample is released at once); its
    /// publisher is then [`Self::last_origin`].
    pub fn receive(&self) -> Result<Option<T>, IpcFrameError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                self.last_origin.set(Some(Origin::of(sample.header())));
                Ok(Some(*sample))
            }
            Ok(None) => Ok(None),
            Err(source) => Err(IpcFrameError::Receive {
                service: self.service.clone(),
                source,
            }),
        }
    }

    /// The publisher of the value [`Self::receive`] returned last (`None` before the
    /// first).
    pub fn last_origin(&self) -> Option<Origin> {
        self.last_origin.get()
    }
}

/// Receives one topic of one subject without an event listener, for a reader that
/// polls on a timer (the dashboard): no notification to take, no socket per topic.
pub struct PolledSubscriber<T: Debug + ZeroCopySend + Copy + 'static> {
    pub service: String,
    pub subscriber: Subscriber<ipc::Service, T, ()>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> PolledSubscriber<T> {
    pub fn new(node: &Node<ipc::Service>, topic: Topic, subject: u32) -> Result<Self, IpcSetupError> {
        let service = topic.service_name(subject);
        let subscriber = stream_subscriber::<T>(node, &service)?;
        Ok(PolledSubscriber { service, subscriber })
    }
}

/// How long a 100 Hz stream may be silent before it counts as lost.
pub const SOURCE_LOST_AFTER: Duration = Duration::from_millis(250);

/// Open files the publisher of one topic holds (iceoryx2 0.10: 2 109 for 100 subjects
/// of three topics, measured in `/proc/<pid>/fd`), and those the process needs besides.
pub const FILES_PER_TOPIC: u64 = 7;
const FILES_BESIDES: u64 = 128;

/// Raises the open-file limit to its hard limit if the publishers of `topics` topics
/// for each of `subjects` need more than the soft one; refuses when even the hard limit
/// is too low.
pub fn reserve_open_files(subjects: usize, topics: u64) -> Result<(), IpcSetupError> {
    let per_subject = topics * FILES_PER_TOPIC;
    let needed = subjects as u64 * per_subject + FILES_BESIDES;
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit/setrlimit with a valid rlimit for this process.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut limit) != 0 || limit.rlim_cur >= needed {
            return Ok(());
        }
        if limit.rlim_max >= needed {
            limit.rlim_cur = needed;
            if libc::setrlimit(libc::RLIMIT_NOFILE, &limit) == 0 {
                return Ok(());
            }
        }
    }
    Err(IpcSetupError::OpenFiles {
        subjects,
        per_subject,
        needed,
        limit: limit.rlim_max,
    })
}

/// Least time between two sweeps for dead nodes in one process.
pub const DEAD_NODE_SWEEP_PERIOD: Duration = Duration::from_secs(1);

/// Removes what the nodes of dead processes left (their services' listeners then
/// receive [`DEAD_EVENT`]), at most once per [`DEAD_NODE_SWEEP_PERIOD`] in this process
/// however many streams ask: a sweep lists and parses every node of the host, so one
/// per stream per missed deadline grows with streams × nodes.
pub fn sweep_dead_nodes(node: &Node<ipc::Service>) {
    static LAST_NS: AtomicU64 = AtomicU64::new(0);
    let now = crate::support::clock::monotonic_ns();
    let last = LAST_NS.load(Ordering::Relaxed);
    let due = last == 0 || now.saturating_sub(last) >= DEAD_NODE_SWEEP_PERIOD.as_nanos() as u64;
    if due
        && LAST_NS
            .compare_exchange(last, now, Ordering::Relaxed, Ordering::Relaxed)
            .is_ok()
    {
        node.try_cleanup_dead_nodes();
    }
}

/// Sleeps on `node` until `deadline`; true when the process was asked to terminate
/// (SIGINT/SIGTERM, when the node handles signals). Any other signal that interrupts
/// the sleep (SIGSTOP and SIGCONT, a debugger attaching, SIGWINCH) resumes it.
pub fn sleep_until(node: &Node<ipc::Service>, deadline: std::time::Instant) -> bool {
    loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        match node.wait(left) {
            Ok(()) => return false,
            Err(NodeWaitFailure::TerminationRequest) => return true,
            Err(NodeWaitFailure::Interrupt) if left.is_zero() => return false,
            Err(NodeWaitFailure::Interrupt) => {}
        }
    }
}

/// Lets `?` take an [`IpcSetupError`] or an [`IpcFrameError`] into an error enum whose
/// `Ipc` variant holds an [`IpcError`].
macro_rules! ipc_error_from {
    ($($t:ty),+) => {$(
        impl From<$crate::ipc::IpcSetupError> for $t {
            fn from(e: $crate::ipc::IpcSetupError) -> Self {
                Self::Ipc(e.into())
            }
        }
        impl From<$crate::ipc::IpcFrameError> for $t {
            fn from(e: $crate::ipc::IpcFrameError) -> Self {
                Self::Ipc(e.into())
            }
        }
    )+};
}
pub(crate) use ipc_error_from;
