//! Who may hold a connection to the dashboard, and for how long.
//!
//! Every accepted connection takes a slot; at most [`ConnectionLimits::max`] are held
//! (each one an open file). A connection is *waiting* until one of its requests passes
//! the checks (the token when one is set, the `Host`), then *admitted*. Waiting
//! connections may use all slots but [`ConnectionLimits::reserved`], which are kept
//! for admitted ones, and at most [`ConnectionLimits::per_source`] of them may come
//! from one address (IPv4) or /64 (IPv6). When a new connection finds no room, the
//! oldest waiting connection of its source, or else the oldest waiting one of all, is
//! closed to make room (passing over the few oldest whose request has arrived but not
//! been read yet): a client that connects and sends its request at once is not kept
//! out by connections that send nothing. Only when every slot is admitted is the
//! new connection refused, at once (a 503 written if the socket takes it, then closed),
//! so that no file is held for it.
//!
//! Deadlines, enforced by the connection's I/O ([`ConnIo`]): a waiting connection must
//! send a request that passes within [`ConnectionLimits::head_timeout`] of connecting
//! (idle and half-sent connections alike), in at most
//! [`ConnectionLimits::max_head_bytes`]; an admitted connection is closed once it moved
//! no byte for [`ConnectionLimits::idle_timeout`], and a request head it starts must be
//! complete within `head_timeout`. WebSockets (admitted, upgraded) have no deadline.
//! A waiting connection closed (to make room, past its deadline, or for too large a
//! head) is reset rather than shut down: no TIME_WAIT state is left behind for it.
//!
//! After many connections end, freed memory is handed back to the system (glibc keeps
//! it otherwise).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::future::Future;
use std::io;
use std::net::{IpAddr, SocketAddr};
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll, Waker};
use std::time::Duration;

use axum::extract::connect_info::Connected;
use axum::serve::IncomingStream;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::time::{Instant, Sleep};

use super::DashboardError;

/// Default of `--max-connections`: a browser showing a page uses a few connections
/// (its page, scripts and style, one WebSocket), so this serves a hundred and more
/// browsers at once, and its memory stays small (about 20 KiB per connection).
pub const DEFAULT_MAX_CONNECTIONS: usize = 1024;
/// Fewest and most connections `--max-connections` takes.
pub const MIN_CONNECTIONS: usize = 8;
pub const MAX_CONNECTIONS: usize = 1 << 20;
/// Connections closed to make room but not yet gone that may be held beyond the cap
/// (their files are released within a scheduler turn); with that many, accepting waits
/// for them (new connections wait in the system's accept queue, holding no file).
const CLOSING_SLACK: usize = 64;
/// Open files kept beyond the connections for everything else (the topics' shared
/// memory, the runtime, the log).
const OTHER_FILES: usize = 64;
/// Connections gone since the most held that make the dashboard hand memory back.
const TRIM_AFTER: usize = 64;
/// Oldest waiting connections looked at for one whose request has not arrived.
const CANDIDATES: usize = 16;
/// At most one log line about making room per this interval.
const WARN_EVERY: Duration = Duration::from_secs(10);

/// The answer of a connection refused because every slot is admitted.
const REFUSED: &[u8] = b"HTTP/1.1 503 Service Unavailable\r\nconnection: close\r\n\
content-type: application/json\r\nretry-after: 5\r\ncontent-length: 62\r\n\r\n\
{\"error\":\"the dashboard holds as many connections as it may\"}\n";

/// The connection cap and deadlines of a dashboard.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConnectionLimits {
    /// Connections held at most.
    pub max: usize,
    /// Of `max`, slots only admitted connections may take.
    pub reserved: usize,
    /// Waiting connections from one address (IPv4) or /64 (IPv6).
    pub per_source: usize,
    /// From connecting to a request that passes; from the first byte of a later
    /// request to the end of its head.
    pub head_timeout: Duration,
    /// An admitted connection that moves no byte for this long is closed.
    pub idle_timeout: Duration,
    /// Bytes a waiting connection may send before a request passes, and a later
    /// request's head at most.
    pub max_head_bytes: usize,
}

impl ConnectionLimits {
    /// `max` connections, a quarter of them kept for admitted ones, an eighth of the
    /// others per source; 10 s to send a request, 60 s idle, 16 KiB of request head.
    pub fn new(max: usize) -> Self {
        let reserved = max / 4;
        ConnectionLimits {
            max,
            reserved,
            per_source: ((max - reserved) / 8).max(4),
            head_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(60),
            max_head_bytes: 16 * 1024,
        }
    }

    /// These limits for `max` connections (the room kept and per source scaled as in
    /// [`ConnectionLimits::new`], the deadlines kept).
    pub fn with_max(self, max: usize) -> Self {
        let scaled = ConnectionLimits::new(max);
        ConnectionLimits {
            max,
            reserved: scaled.reserved,
            per_source: scaled.per_source,
            ..self
        }
    }

    pub(crate) fn validate(&self) -> Result<(), DashboardError> {
        if !(MIN_CONNECTIONS..=MAX_CONNECTIONS).contains(&self.max) {
            return Err(DashboardError::MaxConnections(self.max));
        }
        if self.reserved >= self.max || self.per_source == 0 {
            return Err(DashboardError::ConnectionLimits(
                "the reserved slots must leave room for waiting connections, and each source must have one",
            ));
        }
        if self.head_timeout.is_zero() || self.idle_timeout.is_zero() {
            return Err(DashboardError::ConnectionLimits(
                "connection timeouts must be positive",
            ));
        }
        if self.max_head_bytes < 1024 {
            return Err(DashboardError::ConnectionLimits(
                "a request head must be allowed 1 KiB at least",
            ));
        }
        Ok(())
    }

    fn waiting_max(&self) -> usize {
        self.max - self.reserved
    }
}

impl Default for ConnectionLimits {
    fn default() -> Self {
        ConnectionLimits::new(DEFAULT_MAX_CONNECTIONS)
    }
}

/// Whose connections count together against [`ConnectionLimits::per_source`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Source {
    V4([u8; 4]),
    V6Net([u8; 8]),
}

impl Source {
    fn of(ip: IpAddr) -> Self {
        match ip.to_canonical() {
            IpAddr::V4(v4) => Source::V4(v4.octets()),
            IpAddr::V6(v6) => {
                let o = v6.octets();
                Source::V6Net([o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7]])
            }
        }
    }
}

const WAITING: u8 = 0;
const ADMITTED: u8 = 1;
/// Closed to make room (or the dashboard stops): its I/O fails at its next poll.
const CLOSED: u8 = 2;

/// What a connection is doing, for its deadlines.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// No request has passed yet.
    Waiting,
    /// Admitted, between requests.
    Idle,
    /// Admitted, a request in a handler.
    Busy,
    /// A WebSocket.
    Upgraded,
}

#[derive(Debug)]
struct Timing {
    phase: Phase,
    accepted: Instant,
    last: Instant,
    /// When the first byte of the next request came (admitted, idle connections).
    head_started: Option<Instant>,
    /// Bytes read while waiting, or of the next request's head.
    head_bytes: usize,
}

/// One connection's slot.
#[derive(Debug)]
pub(crate) struct Conn {
    id: u64,
    source: Source,
    /// The socket, open as long as the slot is listed (its [`ConnIo`] leaves the list,
    /// under the slots' lock, before it closes the socket); -1 if none.
    fd: i32,
    /// WAITING, ADMITTED or CLOSED; changed under the slots' lock.
    class: AtomicU8,
    /// Set with CLOSED: the I/O ends at its next poll.
    ended: AtomicBool,
    /// Set with `Phase::Upgraded`: no more deadlines (a fast path for WebSockets).
    upgraded: AtomicBool,
    waker: Mutex<Option<Waker>>,
    timing: Mutex<Timing>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Conn {
    fn new(id: u64, source: Source, fd: i32, now: Instant) -> Self {
        Conn {
            id,
            source,
            fd,
            class: AtomicU8::new(WAITING),
            ended: AtomicBool::new(false),
            upgraded: AtomicBool::new(false),
            waker: Mutex::new(None),
            timing: Mutex::new(Timing {
                phase: Phase::Waiting,
                accepted: now,
                last: now,
                head_started: None,
                head_bytes: 0,
            }),
        }
    }

    fn end(&self) {
        self.ended.store(true, Ordering::Release);
        if let Some(w) = lock(&self.waker).take() {
            w.wake();
        }
    }

    fn ended(&self) -> bool {
        self.ended.load(Ordering::Acquire)
    }

    fn set_waker(&self, waker: &Waker) {
        let mut w = lock(&self.waker);
        if !w.as_ref().is_some_and(|old| old.will_wake(waker)) {
            *w = Some(waker.clone());
        }
    }

    fn waiting(&self) -> bool {
        lock(&self.timing).phase == Phase::Waiting
    }

    /// When this connection is closed unless it makes progress; None: never.
    fn deadline(&self, limits: &ConnectionLimits) -> Option<(Instant, &'static str)> {
        let t = lock(&self.timing);
        match t.phase {
            Phase::Waiting => Some((
                t.accepted + limits.head_timeout,
                "no request that passes the checks in time",
            )),
            Phase::Idle => {
                let idle = (t.last + limits.idle_timeout, "idle for too long");
                Some(match t.head_started {
                    Some(h) if h + limits.head_timeout < idle.0 => {
                        (h + limits.head_timeout, "a request head not completed in time")
                    }
                    _ => idle,
                })
            }
            Phase::Busy => Some((t.last + limits.idle_timeout, "no progress for too long")),
            Phase::Upgraded => None,
        }
    }

    fn on_read(&self, n: usize, limits: &ConnectionLimits) -> io::Result<()> {
        let now = Instant::now();
        let mut t = lock(&self.timing);
        t.last = now;
        let counted = match t.phase {
            Phase::Waiting => true,
            Phase::Idle => {
                t.head_started.get_or_insert(now);
                true
            }
            Phase::Busy | Phase::Upgraded => false,
        };
        if counted {
            t.head_bytes += n;
            if t.head_bytes > limits.max_head_bytes {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidData,
                    "a request head larger than the dashboard takes",
                ));
            }
        }
        Ok(())
    }

    fn on_write(&self) {
        lock(&self.timing).last = Instant::now();
    }

    fn begin_request(&self) {
        let mut t = lock(&self.timing);
        t.phase = Phase::Busy;
        t.last = Instant::now();
        t.head_started = None;
        t.head_bytes = 0;
    }

    fn end_request(&self, upgraded: bool) {
        let mut t = lock(&self.timing);
        if upgraded {
            t.phase = Phase::Upgraded;
            self.upgraded.store(true, Ordering::Release);
        } else if t.phase == Phase::Busy {
            t.phase = Phase::Idle;
            t.last = Instant::now();
        }
    }
}

#[derive(Debug, Default)]
struct Slots {
    next: u64,
    /// Waiting connections, oldest first.
    waiting: BTreeMap<u64, Arc<Conn>>,
    by_source: HashMap<Source, BTreeSet<u64>>,
    admitted: usize,
    /// Connections whose I/O still exists (files held), closed ones included.
    held: usize,
    /// Most held since memory was last handed back.
    peak: usize,
    made_room: u64,
    refused: u64,
    warned: Option<Instant>,
}

impl Slots {
    fn forget_waiting(&mut self, id: u64, source: Source) {
        self.waiting.remove(&id);
        if let Some(set) = self.by_source.get_mut(&source) {
            set.remove(&id);
            if set.is_empty() {
                self.by_source.remove(&source);
            }
        }
    }

    /// Of `ids` (oldest first), the first few: the oldest with no bytes waiting to be
    /// read (a request that came, not read yet, is not closed), or else the oldest.
    fn victim<'a>(&self, ids: impl Iterator<Item = &'a u64>) -> Option<u64> {
        let mut first = None;
        for &id in ids.take(CANDIDATES) {
            first.get_or_insert(id);
            if self.waiting.get(&id).is_none_or(|c| unread(c.fd) == 0) {
                return Some(id);
            }
        }
        first
    }

    fn close_waiting(&mut self, id: u64) {
        if let Some(c) = self.waiting.get(&id).cloned() {
            self.forget_waiting(id, c.source);
            c.class.store(CLOSED, Ordering::Release);
            c.end();
            self.made_room += 1;
        }
    }
}

/// The slots of one dashboard.
#[derive(Debug)]
pub(crate) struct Registry {
    limits: ConnectionLimits,
    slots: Mutex<Slots>,
    closing: AtomicBool,
    /// Signalled when a connection's file is released while too many are held.
    room: tokio::sync::Notify,
}

/// Counts of a dashboard's connections.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnectionCounts {
    pub waiting: usize,
    pub admitted: usize,
    /// Open connections, those being closed included.
    pub held: usize,
    /// Waiting connections closed to make room, and new ones refused, so far.
    pub made_room: u64,
    pub refused: u64,
}

impl Registry {
    pub(crate) fn new(limits: ConnectionLimits) -> Arc<Self> {
        Arc::new(Registry {
            limits,
            slots: Mutex::default(),
            closing: AtomicBool::new(false),
            room: tokio::sync::Notify::new(),
        })
    }

    pub(crate) fn counts(&self) -> ConnectionCounts {
        let s = lock(&self.slots);
        ConnectionCounts {
            waiting: s.waiting.len(),
            admitted: s.admitted,
            held: s.held,
            made_room: s.made_room,
            refused: s.refused,
        }
    }

    /// A slot for a new connection from `peer`, or None: refuse it.
    fn take(&self, peer: SocketAddr, fd: i32) -> Option<Arc<Conn>> {
        let l = &self.limits;
        let source = Source::of(peer.ip());
        let mut s = lock(&self.slots);
        if self.closing.load(Ordering::Acquire) || s.held >= l.max + CLOSING_SLACK {
            s.refused += 1;
            return None;
        }
        let room_before = s.made_room;
        let of_source = s
            .by_source
            .get(&source)
            .filter(|set| set.len() >= l.per_source)
            .and_then(|set| s.victim(set.iter()));
        if let Some(id) = of_source {
            s.close_waiting(id);
        } else if s.waiting.len() >= l.waiting_max() || s.waiting.len() + s.admitted >= l.max {
            match s.victim(s.waiting.keys()) {
                Some(id) => s.close_waiting(id),
                None => {
                    s.refused += 1;
                    self.warn(&mut s, "every connection is admitted: refusing new ones");
                    return None;
                }
            }
        }
        if s.made_room != room_before {
            self.warn(
                &mut s,
                "closing the oldest connections that sent no request that passes, to make room",
            );
        }
        let id = s.next;
        s.next += 1;
        let conn = Arc::new(Conn::new(id, source, fd, Instant::now()));
        s.waiting.insert(id, conn.clone());
        s.by_source.entry(source).or_default().insert(id);
        s.held += 1;
        s.peak = s.peak.max(s.held);
        Some(conn)
    }

    fn warn(&self, s: &mut Slots, what: &str) {
        let now = Instant::now();
        if s.warned.is_some_and(|t| now < t + WARN_EVERY) {
            return;
        }
        s.warned = Some(now);
        tracing::warn!(
            waiting = s.waiting.len(),
            admitted = s.admitted,
            max = self.limits.max,
            closed_to_make_room = s.made_room,
            refused = s.refused,
            "dashboard connections: {what}"
        );
    }

    /// Moves `conn` from waiting to admitted; false if it was closed meanwhile.
    fn admit(&self, conn: &Conn) -> bool {
        let mut s = lock(&self.slots);
        match conn.class.load(Ordering::Acquire) {
            WAITING => {
                s.forget_waiting(conn.id, conn.source);
                s.admitted += 1;
                conn.class.store(ADMITTED, Ordering::Release);
                true
            }
            ADMITTED => true,
            _ => false,
        }
    }

    fn release(&self, conn: &Conn) {
        let mut s = lock(&self.slots);
        match conn.class.load(Ordering::Acquire) {
            WAITING => s.forget_waiting(conn.id, conn.source),
            ADMITTED => s.admitted -= 1,
            _ => {}
        }
        conn.class.store(CLOSED, Ordering::Release);
        s.held -= 1;
        if s.held + 1 >= self.limits.max + CLOSING_SLACK {
            self.room.notify_waiters();
        }
    }

    /// Whether connections closed to make room still hold too many files.
    fn crowded(&self) -> bool {
        lock(&self.slots).held >= self.limits.max + CLOSING_SLACK
    }

    /// Until fewer files are held than the cap and its slack.
    async fn wait_for_files(&self) {
        while self.crowded() {
            let released = self.room.notified();
            if !self.crowded() {
                break;
            }
            // The closed connections' tasks run meanwhile; the timer is a safeguard.
            let _ = tokio::time::timeout(Duration::from_millis(10), released).await;
        }
    }

    /// The dashboard stops: no new connections, and the waiting ones are closed (the
    /// admitted ones finish their requests).
    pub(crate) fn close(&self) {
        self.closing.store(true, Ordering::Release);
        let mut s = lock(&self.slots);
        let ids: Vec<u64> = s.waiting.keys().copied().collect();
        for id in ids {
            s.close_waiting(id);
        }
    }

    /// Whether enough connections ended since the most held to hand memory back.
    fn should_trim(&self) -> bool {
        let mut s = lock(&self.slots);
        if s.peak >= s.held + TRIM_AFTER {
            s.peak = s.held;
            true
        } else {
            false
        }
    }
}

/// What a request knows of its connection (a request extension, through
/// `ConnectInfo`).
#[derive(Debug, Clone)]
pub struct ConnHandle {
    conn: Arc<Conn>,
    registry: Arc<Registry>,
}

/// A request in a handler; the connection is idle again when it is dropped.
pub(crate) struct Busy {
    conn: Arc<Conn>,
    upgraded: bool,
}

impl Busy {
    /// The response switches protocols: the connection is a WebSocket now.
    pub(crate) fn upgraded(&mut self) {
        self.upgraded = true;
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        self.conn.end_request(self.upgraded);
    }
}

impl ConnHandle {
    /// A request of this connection passed the checks: admits the connection (no
    /// longer closed to make room) and suspends its head deadline while the request
    /// runs. None if the connection was closed to make room meanwhile.
    pub(crate) fn admit(&self) -> Option<Busy> {
        if !self.registry.admit(&self.conn) {
            return None;
        }
        self.conn.begin_request();
        Some(Busy {
            conn: self.conn.clone(),
            upgraded: false,
        })
    }
}

impl Connected<IncomingStream<'_, Limited>> for ConnHandle {
    fn connect_info(stream: IncomingStream<'_, Limited>) -> Self {
        stream.io().handle.clone()
    }
}

/// A TCP connection under its slot's deadlines; its slot is freed when it is dropped.
pub struct ConnIo {
    stream: TcpStream,
    handle: ConnHandle,
    timer: Pin<Box<Sleep>>,
    armed: Option<Instant>,
    /// Set to end with a reset: no orderly shutdown first.
    reset: bool,
}

impl std::fmt::Debug for ConnIo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ConnIo")
            .field("conn", &self.handle.conn.id)
            .finish()
    }
}

impl Drop for ConnIo {
    fn drop(&mut self) {
        self.handle.registry.release(&self.handle.conn);
    }
}

fn closed_to_make_room() -> io::Error {
    io::Error::new(
        io::ErrorKind::ConnectionAborted,
        "closed to make room for other connections",
    )
}

impl ConnIo {
    /// The connection ends with a reset when it is dropped (it leaves no TIME_WAIT).
    fn reset(&mut self, e: io::Error) -> io::Error {
        if !self.reset {
            self.reset = true;
            let _ = self.stream.set_zero_linger();
        }
        e
    }

    fn ended(&mut self) -> io::Error {
        self.reset(closed_to_make_room())
    }

    /// The I/O would block: wakes on the slot's deadline or when the slot is closed.
    fn wait<T>(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<T>> {
        let conn = &self.handle.conn;
        conn.set_waker(cx.waker());
        if conn.ended() {
            return Poll::Ready(Err(self.ended()));
        }
        let Some((deadline, why)) = conn.deadline(&self.handle.registry.limits) else {
            return Poll::Pending;
        };
        if self.armed != Some(deadline) {
            self.timer.as_mut().reset(deadline);
            self.armed = Some(deadline);
        }
        match self.timer.as_mut().poll(cx) {
            Poll::Ready(()) => {
                let e = io::Error::new(io::ErrorKind::TimedOut, why);
                Poll::Ready(Err(if self.handle.conn.waiting() {
                    self.reset(e)
                } else {
                    e
                }))
            }
            Poll::Pending => Poll::Pending,
        }
    }

    /// Whether the slot's rules no longer apply (a WebSocket).
    fn free(&self) -> bool {
        self.handle.conn.upgraded.load(Ordering::Acquire)
    }

    fn wrote(&mut self, r: Poll<io::Result<usize>>, cx: &mut Context<'_>) -> Poll<io::Result<usize>> {
        match r {
            Poll::Ready(Ok(n)) => {
                self.handle.conn.on_write();
                Poll::Ready(Ok(n))
            }
            Poll::Ready(Err(e)) => Poll::Ready(Err(e)),
            Poll::Pending => self.wait(cx),
        }
    }
}

impl AsyncRead for ConnIo {
    fn poll_read(self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        if this.free() {
            return Pin::new(&mut this.stream).poll_read(cx, buf);
        }
        if this.handle.conn.ended() {
            return Poll::Ready(Err(this.ended()));
        }
        let before = buf.filled().len();
        match Pin::new(&mut this.stream).poll_read(cx, buf) {
            Poll::Ready(Ok(())) => {
                let n = buf.filled().len() - before;
                let r = this.handle.conn.on_read(n, &this.handle.registry.limits);
                Poll::Ready(r.map_err(|e| this.reset(e)))
            }
            Poll::Ready(Err(e)) => Poll::Ready(Err(e)),
            Poll::Pending => this.wait(cx),
        }
    }
}

impl AsyncWrite for ConnIo {
    fn poll_write(self: Pin<&mut Self>, cx: &mut Context<'_>, data: &[u8]) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        if this.free() {
            return Pin::new(&mut this.stream).poll_write(cx, data);
        }
        if this.handle.conn.ended() {
            return Poll::Ready(Err(this.ended()));
        }
        let r = Pin::new(&mut this.stream).poll_write(cx, data);
        this.wrote(r, cx)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        if this.free() {
            return Pin::new(&mut this.stream).poll_write_vectored(cx, bufs);
        }
        if this.handle.conn.ended() {
            return Poll::Ready(Err(this.ended()));
        }
        let r = Pin::new(&mut this.stream).poll_write_vectored(cx, bufs);
        this.wrote(r, cx)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        if this.reset {
            return Poll::Ready(Ok(()));
        }
        Pin::new(&mut this.stream).poll_shutdown(cx)
    }
}

/// The dashboard's listener: each connection accepted takes a slot, or is refused.
pub struct Limited {
    listener: TcpListener,
    registry: Arc<Registry>,
}

impl Limited {
    pub(crate) fn new(listener: TcpListener, registry: Arc<Registry>) -> Self {
        Limited { listener, registry }
    }
}

impl axum::serve::Listener for Limited {
    type Io = ConnIo;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (ConnIo, SocketAddr) {
        let mut failed: Option<Instant> = None;
        loop {
            self.registry.wait_for_files().await;
            match self.listener.accept().await {
                Ok((stream, peer)) => match self.registry.take(peer, raw_fd(&stream)) {
                    Some(conn) => {
                        let handle = ConnHandle {
                            conn,
                            registry: self.registry.clone(),
                        };
                        let far = Instant::now() + Duration::from_secs(86_400);
                        let io = ConnIo {
                            stream,
                            handle,
                            timer: Box::pin(tokio::time::sleep_until(far)),
                            armed: None,
                            reset: false,
                        };
                        return (io, peer);
                    }
                    None => {
                        // Best effort: a socket just accepted takes this much at once.
                        let _ = stream.try_write(REFUSED);
                    }
                },
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::ConnectionAborted
                            | io::ErrorKind::ConnectionReset
                            | io::ErrorKind::ConnectionRefused
                    ) => {}
                Err(e) => {
                    // Out of files (another part of the process holds more than
                    // planned) or of memory: wait a little rather than spin.
                    if failed.is_none_or(|t| t.elapsed() >= WARN_EVERY) {
                        tracing::warn!(error = %e, "dashboard: accepting a connection");
                        failed = Some(Instant::now());
                    }
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            }
        }
    }

    fn local_addr(&self) -> io::Result<SocketAddr> {
        self.listener.local_addr()
    }
}

#[cfg(unix)]
fn raw_fd(stream: &TcpStream) -> i32 {
    std::os::fd::AsRawFd::as_raw_fd(stream)
}

#[cfg(not(unix))]
fn raw_fd(_: &TcpStream) -> i32 {
    -1
}

/// Bytes received on socket `fd` and not read yet (0 if unknown).
fn unread(fd: i32) -> usize {
    #[cfg(unix)]
    if fd >= 0 {
        let mut n: libc::c_int = 0;
        // SAFETY: `fd` is an open socket (see `Conn::fd`); FIONREAD writes one int.
        if unsafe { libc::ioctl(fd, libc::FIONREAD, &mut n) } == 0 {
            return n.max(0) as usize;
        }
    }
    let _ = fd;
    0
}

/// Hands freed memory back to the system whenever many connections ended, until
/// `stop` turns true.
pub(crate) async fn hand_back_memory(registry: Arc<Registry>, mut stop: tokio::sync::watch::Receiver<bool>) {
    let mut every = tokio::time::interval(Duration::from_secs(1));
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            _ = every.tick() => {}
            _ = stop.changed() => return,
        }
        if *stop.borrow() {
            return;
        }
        if registry.should_trim() {
            let _ = tokio::task::spawn_blocking(trim).await;
        }
    }
}

fn trim() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only releases free memory of the allocator's own arenas.
    unsafe {
        libc::malloc_trim(0);
    }
}

/// How many of `max` connections this process may hold beside the files it has open:
/// raises its soft open-file limit (RLIMIT_NOFILE) up to the hard one if needed; fewer
/// than `max` if even the hard limit is too low (an error below [`MIN_CONNECTIONS`]).
pub(crate) fn make_room_for(max: usize) -> Result<usize, DashboardError> {
    #[cfg(unix)]
    {
        let open = std::fs::read_dir("/proc/self/fd")
            .or_else(|_| std::fs::read_dir("/dev/fd"))
            .map(|d| d.count())
            .unwrap_or(OTHER_FILES);
        let beside = open + CLOSING_SLACK + OTHER_FILES;
        let need = beside + max;
        let mut lim = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: getrlimit writes the struct it is given.
        if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) } != 0 {
            return Ok(max);
        }
        let as_usize = |r: libc::rlim_t| usize::try_from(r).unwrap_or(usize::MAX);
        if as_usize(lim.rlim_cur) >= need {
            return Ok(max);
        }
        let target = need.min(as_usize(lim.rlim_max));
        let raised = libc::rlimit {
            rlim_cur: target as libc::rlim_t,
            rlim_max: lim.rlim_max,
        };
        // SAFETY: setrlimit reads the struct it is given.
        let limit = if unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &raised) } == 0 {
            target
        } else {
            as_usize(lim.rlim_cur)
        };
        let fits = limit.saturating_sub(beside).min(max);
        if fits < MIN_CONNECTIONS {
            return Err(DashboardError::OpenFiles { max, need, limit });
        }
        Ok(fits)
    }
    #[cfg(not(unix))]
    {
        Ok(max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peer(ip: &str) -> SocketAddr {
        SocketAddr::new(ip.parse().unwrap(), 40000)
    }

    fn limits(max: usize) -> ConnectionLimits {
        ConnectionLimits::new(max)
    }

    #[test]
    fn defaults_keep_a_quarter_for_admitted_connections() {
        let l = ConnectionLimits::default();
        assert_eq!(
            (l.max, l.reserved, l.waiting_max(), l.per_source),
            (1024, 256, 768, 96)
        );
        l.validate().unwrap();
        assert!(ConnectionLimits::new(4).validate().is_err());
    }

    #[tokio::test]
    async fn a_full_source_gives_up_its_oldest_and_a_full_cap_the_oldest_of_all() {
        let r = Registry::new(limits(16)); // 12 waiting at most, 4 per source
        let a: Vec<_> = (0..4).map(|_| r.take(peer("10.0.0.1"), -1).unwrap()).collect();
        let fifth = r.take(peer("10.0.0.1"), -1).unwrap();
        assert!(a[0].ended() && !a[1].ended(), "the source's oldest made room");
        assert_eq!(r.counts().waiting, 4);
        let others: Vec<_> = (0..8)
            .map(|i| r.take(peer(&format!("10.0.1.{i}")), -1).unwrap())
            .collect();
        assert_eq!(r.counts().waiting, 12);
        let newest = r.take(peer("10.0.2.1"), -1).unwrap();
        assert!(a[1].ended(), "the oldest of all made room");
        assert!(!fifth.ended() && !others[0].ended() && !newest.ended());
        assert_eq!(r.counts().waiting, 12);
        // Admitted connections are never closed to make room.
        for c in &others {
            assert!(r.admit(c));
        }
        assert_eq!(r.counts().admitted, 8);
        for i in 0..20 {
            r.take(peer(&format!("10.0.3.{i}")), -1).unwrap();
        }
        assert!(others.iter().all(|c| !c.ended()));
        assert_eq!(r.counts().waiting + r.counts().admitted, 16);
    }

    #[tokio::test]
    async fn when_every_slot_is_admitted_new_connections_are_refused() {
        let r = Registry::new(limits(8));
        let held: Vec<_> = (0..8)
            .map(|i| r.take(peer(&format!("10.0.0.{i}")), -1).unwrap())
            .collect();
        assert_eq!(r.counts().waiting, 6, "two slots kept for admitted connections");
        for c in held.iter().filter(|c| !c.ended()) {
            assert!(r.admit(c));
        }
        for i in 0..2 {
            let c = r.take(peer(&format!("10.0.1.{i}")), -1).unwrap();
            assert!(r.admit(&c));
        }
        assert_eq!(r.counts().admitted, 8);
        assert!(r.take(peer("10.0.2.1"), -1).is_none());
        assert_eq!(r.counts().refused, 1);
    }

    #[test]
    fn the_refusal_is_one_whole_response() {
        let text = std::str::from_utf8(REFUSED).unwrap();
        let (head, body) = text.split_once("\r\n\r\n").unwrap();
        let length: usize = head
            .lines()
            .find_map(|l| l.strip_prefix("content-length: "))
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(length, body.len());
        assert!(serde_json::from_str::<serde_json::Value>(body).is_ok());
    }

    #[test]
    fn ipv6_sources_are_their_64() {
        assert_eq!(
            Source::of("2001:db8:1:2::1".parse().unwrap()),
            Source::of("2001:db8:1:2:ffff::9".parse().unwrap())
        );
        assert_eq!(
            Source::of("::ffff:10.0.0.1".parse().unwrap()),
            Source::of("10.0.0.1".parse().unwrap())
        );
    }
}
