//! The live view in the browser: a process of its own that reads the service's topics
//! (never writes them, unless control is allowed) and pushes what the pages show over
//! WebSocket.
//!
//! Data flow: [`reader`] (iceoryx2 topics, polled) → [`state::Hub`] (one
//! [`state::SubjectState`] per subject, buffers allocated once) → [`push`] (messages at
//! the pages' rates: the overview a few times a second, one subject's page 25 times a
//! second, with the stick figure from [`crate::dynamics::forward_kinematics`]; one
//! bounded queue per browser that drops, and counts, what a slow browser cannot take)
//! → [`server`] (axum: pages from `web/`, the WebSocket, control requests; token,
//! host and origin checks, content-security policy), over [`connections`] (the
//! connection cap, room kept for clients that passed the checks, deadlines for idle
//! and half-sent requests).

pub mod connections;
pub mod push;
pub mod reader;
pub mod server;
pub mod state;

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::ipc::{IpcError, IpcSettings};
use crate::model::Model;
use crate::pipeline::monitor::Limits;

pub use connections::{ConnectionLimits, DEFAULT_MAX_CONNECTIONS};

/// Most subjects one dashboard shows.
pub const MAX_SUBJECTS: usize = 1024;
/// Default listening address: loopback only.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:8080";

/// Which subjects the dashboard shows, and where their topics are.
#[derive(Debug, Clone)]
pub struct Subjects {
    /// Subject ids and their alert levels, in display order.
    pub listed: Vec<(u32, Limits)>,
    /// Read the outputs of this gateway instead of each subject's own topics.
    pub gateway: Option<String>,
    /// On a gateway, also show every subject that appears, with `default_limits`.
    pub every_seen: bool,
    pub default_limits: Limits,
}

/// How the dashboard serves.
#[derive(Debug, Clone)]
pub struct DashboardConfig {
    pub listen: SocketAddr,
    /// Required of every request when set (header, cookie or `?token=`).
    pub token: Option<String>,
    /// Whether the pages may ask the service to calibrate or change the hand load.
    pub allow_control: bool,
    pub subjects: Subjects,
    /// Rates of the overview's and of a subject page's updates, Hz.
    pub overview_hz: f64,
    pub subject_hz: f64,
    /// Messages queued per browser before the dashboard drops its updates.
    pub client_queue: usize,
    /// How often the topics are read.
    pub poll: Duration,
    /// Connections held at most, and the deadlines of idle and half-sent requests.
    pub connections: ConnectionLimits,
}

impl DashboardConfig {
    pub fn new(listen: SocketAddr, subjects: Subjects) -> Self {
        DashboardConfig {
            listen,
            token: None,
            allow_control: false,
            subjects,
            overview_hz: 5.0,
            subject_hz: 25.0,
            client_queue: 16,
            poll: Duration::from_millis(20),
            connections: ConnectionLimits::default(),
        }
    }

    pub fn validate(&self) -> Result<(), DashboardError> {
        match &self.token {
            Some(t) => check_token(t)?,
            None if !self.listen.ip().is_loopback() => {
                return Err(DashboardError::TokenRequired(self.listen))
            }
            None => {}
        }
        self.connections.validate()?;
        let rate = |hz: f64| hz.is_finite() && (0.5..=100.0).contains(&hz);
        if !rate(self.overview_hz) || !rate(self.subject_hz) {
            return Err(DashboardError::Rate);
        }
        if self.subjects.listed.len() > MAX_SUBJECTS {
            return Err(DashboardError::TooManySubjects(self.subjects.listed.len()));
        }
        if self.subjects.listed.is_empty() && !(self.subjects.gateway.is_some() && self.subjects.every_seen) {
            return Err(DashboardError::NoSubjects);
        }
        Ok(())
    }
}

/// Shortest token accepted, characters.
pub const MIN_TOKEN: usize = 16;
/// The characters a token may hold: those of a bearer token (RFC 6750's b64token),
/// which a cookie value, an `Authorization: Bearer` header and a URL's query carry
/// unchanged.
pub const TOKEN_CHARACTERS: &str = "A-Z a-z 0-9 . _ ~ + / = -";

/// Whether `b` may be part of a token (see [`TOKEN_CHARACTERS`]).
pub fn token_byte(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b"._~+/=-".contains(&b)
}

/// Refuses an empty token, a short one, or one with a character outside
/// [`TOKEN_CHARACTERS`] (which a cookie would not carry: `;`, `,`, spaces, quotes).
pub fn check_token(token: &str) -> Result<(), DashboardError> {
    if token.is_empty() {
        return Err(DashboardError::EmptyToken);
    }
    if let Some(c) = token.chars().find(|&c| !c.is_ascii() || !token_byte(c as u8)) {
        return Err(DashboardError::TokenCharacter(c));
    }
    if token.len() < MIN_TOKEN {
        return Err(DashboardError::TokenTooShort(token.len()));
    }
    Ok(())
}

/// Why the dashboard did not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum DashboardError {
    #[error(
        "{0} is not a loopback address: anyone who can reach it could watch, so a token is required (--token or --token-file)"
    )]
    TokenRequired(SocketAddr),
    #[error("the token is empty")]
    EmptyToken,
    #[error(
        "the token contains {0:?}: a token is made of {TOKEN_CHARACTERS} only (what a cookie, an \
         `Authorization: Bearer` header and a URL carry unchanged)"
    )]
    TokenCharacter(char),
    #[error("the token has {0} characters: at least {MIN_TOKEN} are needed")]
    TokenTooShort(usize),
    #[error(
        "--max-connections {0}: from {min} to {max}",
        min = connections::MIN_CONNECTIONS,
        max = connections::MAX_CONNECTIONS
    )]
    MaxConnections(usize),
    #[error("connection limits: {0}")]
    ConnectionLimits(&'static str),
    #[error(
        "--max-connections {max} needs {need} open files, but this process may open only {limit} \
         (RLIMIT_NOFILE), too few for {min} connections: raise the limit (ulimit -n, ulimit -Hn)",
        min = connections::MIN_CONNECTIONS
    )]
    OpenFiles { max: usize, need: usize, limit: usize },
    #[error("update rates must be 0.5 to 100 Hz")]
    Rate,
    #[error("{0} subjects: at most {MAX_SUBJECTS}")]
    TooManySubjects(usize),
    #[error("no subjects to show (name them, or read a gateway and show every subject seen)")]
    NoSubjects,
    #[error("listening on {addr}")]
    Listen {
        addr: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    #[error("serving")]
    Serve(#[source] std::io::Error),
    #[error("reading the service's topics")]
    Ipc(#[from] IpcError),
    #[error("the topic reader thread ended before it opened the topics")]
    ReaderGone,
}

/// Binds `config.listen`; see [`serve_on`].
pub async fn serve(
    config: DashboardConfig,
    model: Arc<Model>,
    settings: IpcSettings,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
    on_listening: impl FnOnce(SocketAddr),
) -> Result<(), DashboardError> {
    config.validate()?;
    let listener = bind(config.listen).map_err(|source| DashboardError::Listen {
        addr: config.listen,
        source,
    })?;
    let addr = listener.local_addr().map_err(DashboardError::Serve)?;
    serve_on(listener, config, model, settings, shutdown, on_listening, addr).await
}

/// Connections the system queues for the dashboard to accept (it caps this at
/// `net.core.somaxconn`): a burst of connections waits there, holding no file, rather
/// than having its SYNs dropped (a client retries one only after a second).
pub const LISTEN_BACKLOG: u32 = 4096;

fn bind(addr: SocketAddr) -> std::io::Result<tokio::net::TcpListener> {
    let socket = match addr {
        SocketAddr::V4(_) => tokio::net::TcpSocket::new_v4()?,
        SocketAddr::V6(_) => tokio::net::TcpSocket::new_v6()?,
    };
    #[cfg(unix)]
    socket.set_reuseaddr(true)?;
    socket.bind(addr)?;
    socket.listen(LISTEN_BACKLOG)
}

/// Serves on `listener` until `shutdown` completes: opens the topics (an error if they
/// cannot be opened), calls `on_listening` with the address, then answers requests.
pub async fn serve_on(
    listener: tokio::net::TcpListener,
    mut config: DashboardConfig,
    model: Arc<Model>,
    settings: IpcSettings,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
    on_listening: impl FnOnce(SocketAddr),
    addr: SocketAddr,
) -> Result<(), DashboardError> {
    config.listen = addr;
    config.validate()?;
    let nv = model.nv();
    let hub = {
        let mut hub = state::Hub::default();
        for &(id, limits) in &config.subjects.listed {
            hub.add(id, limits, nv);
        }
        Arc::new(Mutex::new(hub))
    };
    let stop = Arc::new(AtomicBool::new(false));
    let (control_tx, control_rx) = std::sync::mpsc::channel();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let reader = {
        let setup = reader::ReaderSetup {
            settings,
            subjects: config.subjects.clone(),
            nv,
            poll: config.poll,
        };
        let (hub, stop) = (hub.clone(), stop.clone());
        std::thread::Builder::new()
            .name("dashboard-reader".into())
            .spawn(move || reader::run(setup, hub, control_rx, stop, ready_tx))
            .map_err(DashboardError::Serve)?
    };
    let opened = tokio::task::spawn_blocking(move || ready_rx.recv())
        .await
        .map_err(|_| DashboardError::ReaderGone)?;
    match opened {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            let _ = reader.join();
            return Err(e.into());
        }
        Err(_) => return Err(DashboardError::ReaderGone),
    }
    // The topics are open: the files they hold are counted.
    match connections::make_room_for(config.connections.max) {
        Ok(fits) if fits < config.connections.max => {
            tracing::warn!(
                "--max-connections {}: the open-file limit (RLIMIT_NOFILE, hard) leaves room for {fits} \
                 connections only; holding at most {fits} (raise the limit with ulimit -Hn)",
                config.connections.max
            );
            config.connections = config.connections.with_max(fits);
        }
        Ok(_) => {}
        Err(e) => {
            stop.store(true, Ordering::Relaxed);
            let _ = tokio::task::spawn_blocking(move || reader.join()).await;
            return Err(e);
        }
    }
    let registry = connections::Registry::new(config.connections);
    let clients = Arc::new(push::Clients::default());
    let pusher = tokio::spawn(push::run(
        push::Pusher::new(&config, model.clone()),
        hub.clone(),
        clients.clone(),
        stop.clone(),
    ));
    let (closing_tx, closing) = tokio::sync::watch::channel(false);
    let trimmer = tokio::spawn(connections::hand_back_memory(registry.clone(), closing.clone()));
    let shutdown = {
        let registry = registry.clone();
        async move {
            shutdown.await;
            let _ = closing_tx.send(true);
            registry.close();
        }
    };
    let app = server::router(server::AppState {
        config: Arc::new(config),
        hub,
        clients,
        model,
        controls: Arc::new(Mutex::new(control_tx)),
        closing,
    });
    on_listening(addr);
    let listener = connections::Limited::new(listener, registry.clone());
    let served = axum::serve(
        listener,
        app.into_make_service_with_connect_info::<connections::ConnHandle>(),
    )
    .with_graceful_shutdown(shutdown)
    .await
    .map_err(DashboardError::Serve);
    stop.store(true, Ordering::Relaxed);
    let counts = registry.counts();
    if counts.made_room + counts.refused > 0 {
        tracing::info!(
            closed_to_make_room = counts.made_room,
            refused = counts.refused,
            "dashboard connections over its stay"
        );
    }
    let _ = trimmer.await;
    let _ = pusher.await;
    let _ = tokio::task::spawn_blocking(move || reader.join()).await;
    served
}

crate::ipc::ipc_error_from!(DashboardError);
