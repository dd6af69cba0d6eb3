//! The dashboard under connections that never send a request: 20 000 idle and 500
//! half-sent ones against a token dashboard (a process of its own) leave a client its
//! page within 1 s, the dashboard holds no more than its cap, closes them all after its
//! deadline and hands the memory back. In-process: the deadlines of idle, half-sent,
//! oversized and kept-alive connections, WebSockets kept past them, the room kept for
//! admitted connections and the refusal once every slot is admitted. And the token:
//! an empty or readable token file, a token a cookie would not carry, the
//! case-insensitive `Bearer` scheme, every allowed character through the cookie.
//!
//! The connections are held by child processes (this test binary, run as
//! `hold_connections`), 10 000 each at most, so that no process needs more open files
//! than the machine allows; they come from many loopback addresses (127.0.x.y), as
//! from many hosts.

mod common;

use std::io::{Read, Write};
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, TcpStream};
use std::os::fd::FromRawFd;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::dashboard::start;
use common::procs::{ergostream, output, spawn_collecting, wait_for, Lines, Prefix, Proc};
use ergostream::dashboard::{check_token, ConnectionLimits, DashboardConfig, Subjects};
use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

const TOKEN: &str = "limits-test-token-0123456789";

// ---------------------------------------------------------------- plumbing

/// Raises this process's soft open-file limit to its hard one; the limit after.
fn raise_open_files() -> u64 {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit/setrlimit read and write the struct they are given.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) != 0 {
            return 1024;
        }
        if lim.rlim_cur < lim.rlim_max {
            let raised = libc::rlimit {
                rlim_cur: lim.rlim_max,
                rlim_max: lim.rlim_max,
            };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &raised) == 0 {
                lim.rlim_cur = lim.rlim_max;
            }
        }
    }
    lim.rlim_cur
}

fn sockaddr(ip: Ipv4Addr, port: u16) -> libc::sockaddr_in {
    libc::sockaddr_in {
        sin_family: libc::AF_INET as libc::sa_family_t,
        sin_port: port.to_be(),
        sin_addr: libc::in_addr {
            s_addr: u32::from(ip).to_be(),
        },
        sin_zero: [0; 8],
    }
}

/// A TCP connection to `to` from address `from` (any loopback address is local).
fn connect_from(from: Option<Ipv4Addr>, to: SocketAddrV4) -> std::io::Result<TcpStream> {
    let len = std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t;
    // SAFETY: a socket of our own, given to a TcpStream at once (closed on every path);
    // the option and address structs live across the calls that read them.
    unsafe {
        let fd = libc::socket(libc::AF_INET, libc::SOCK_STREAM | libc::SOCK_CLOEXEC, 0);
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        let stream = TcpStream::from_raw_fd(fd);
        // connect(2) gives up after this (SO_SNDTIMEO bounds it on Linux).
        let tv = libc::timeval {
            tv_sec: 10,
            tv_usec: 0,
        };
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_SNDTIMEO,
            &tv as *const libc::timeval as *const libc::c_void,
            std::mem::size_of::<libc::timeval>() as libc::socklen_t,
        );
        if let Some(ip) = from {
            // The port is chosen at connect, per destination: no port runs out.
            let one: libc::c_int = 1;
            libc::setsockopt(
                fd,
                libc::IPPROTO_IP,
                libc::IP_BIND_ADDRESS_NO_PORT,
                &one as *const libc::c_int as *const libc::c_void,
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            );
            let a = sockaddr(ip, 0);
            if libc::bind(fd, &a as *const libc::sockaddr_in as *const libc::sockaddr, len) != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
        let a = sockaddr(*to.ip(), to.port());
        if libc::connect(fd, &a as *const libc::sockaddr_in as *const libc::sockaddr, len) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(stream)
    }
}

fn v4(addr: SocketAddr) -> SocketAddrV4 {
    match addr {
        SocketAddr::V4(a) => a,
        SocketAddr::V6(_) => panic!("a loopback IPv4 dashboard"),
    }
}

/// The `i`-th of `spread` loopback addresses from `first` (the last octet counts).
fn source(first: Ipv4Addr, spread: u32, i: u32) -> Option<Ipv4Addr> {
    (spread > 0).then(|| Ipv4Addr::from(u32::from(first) + i % spread))
}

struct Reply {
    status: u16,
    head: String,
    body: String,
}

impl Reply {
    fn header(&self, name: &str) -> Option<&str> {
        self.head.lines().find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.eq_ignore_ascii_case(name).then(|| v.trim())
        })
    }
}

/// One response (its head, then `content-length` bytes) from `s`.
fn read_reply(s: &mut TcpStream) -> std::io::Result<Reply> {
    let mut raw = Vec::new();
    let mut chunk = [0u8; 4096];
    let end = loop {
        if let Some(i) = raw.windows(4).position(|w| w == b"\r\n\r\n") {
            break i;
        }
        let n = s.read(&mut chunk)?;
        if n == 0 {
            return Err(std::io::ErrorKind::UnexpectedEof.into());
        }
        raw.extend_from_slice(&chunk[..n]);
    };
    let head = String::from_utf8_lossy(&raw[..end]).into_owned();
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let mut reply = Reply {
        status,
        head,
        body: String::new(),
    };
    let length: usize = reply
        .header("content-length")
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let mut body = raw[end + 4..].to_vec();
    while body.len() < length {
        let n = s.read(&mut chunk)?;
        if n == 0 {
            return Err(std::io::ErrorKind::UnexpectedEof.into());
        }
        body.extend_from_slice(&chunk[..n]);
    }
    reply.body = String::from_utf8_lossy(&body).into_owned();
    Ok(reply)
}

/// Sends `GET path` with `headers` on `s` (kept alive unless a header says otherwise).
fn send_get(s: &mut TcpStream, addr: SocketAddr, path: &str, headers: &[(&str, &str)]) {
    let mut req = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\n");
    for (k, v) in headers {
        req += &format!("{k}: {v}\r\n");
    }
    req += "\r\n";
    s.write_all(req.as_bytes()).unwrap();
}

/// One request on a connection of its own, closed after the response.
fn get(addr: SocketAddr, path: &str, headers: &[(&str, &str)]) -> Reply {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut h = headers.to_vec();
    h.push(("Connection", "close"));
    send_get(&mut s, addr, path, &h);
    read_reply(&mut s).unwrap()
}

/// How long until the server closed `s` (end of file or reset), None if it is still
/// open after `within`.
fn closed_after(s: &mut TcpStream, within: Duration) -> Option<Duration> {
    let start = Instant::now();
    let mut buf = [0u8; 4096];
    loop {
        let left = within.checked_sub(start.elapsed())?;
        s.set_read_timeout(Some(left.max(Duration::from_millis(1))))
            .unwrap();
        match s.read(&mut buf) {
            Ok(0) => return Some(start.elapsed()),
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if start.elapsed() >= within {
                    return None;
                }
            }
            Err(_) => return Some(start.elapsed()),
        }
    }
}

/// Whether the server closed `s` already (nothing more to read).
fn is_closed(s: &mut TcpStream) -> bool {
    closed_after(s, Duration::from_millis(50)).is_some()
}

fn config(subjects: &[u32]) -> DashboardConfig {
    DashboardConfig::new(
        "127.0.0.1:0".parse().unwrap(),
        Subjects {
            listed: subjects.iter().map(|&s| (s, Default::default())).collect(),
            gateway: None,
            every_seen: false,
            default_limits: Default::default(),
        },
    )
}

/// A WebSocket client in a thread of its own: counts the updates it gets, says whether
/// its socket ended; stopped when dropped.
struct Watcher {
    updates: Arc<AtomicUsize>,
    ended: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Watcher {
    /// Opens `/ws` with the token and asks for the overview after `quiet` (nothing
    /// moves on the socket until then).
    fn start(addr: SocketAddr, token: &str, quiet: Duration) -> Self {
        let updates = Arc::new(AtomicUsize::new(0));
        let ended = Arc::new(AtomicBool::new(false));
        let stop = Arc::new(AtomicBool::new(false));
        let (u, e, st) = (updates.clone(), ended.clone(), stop.clone());
        let mut req = format!("ws://{addr}/ws").into_client_request().unwrap();
        req.headers_mut()
            .insert("Authorization", format!("bearer {token}").parse().unwrap());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .unwrap();
            rt.block_on(async move {
                let (mut ws, _) = tokio_tungstenite::connect_async(req)
                    .await
                    .expect("the WebSocket opens");
                let _ = ready_tx.send(());
                tokio::time::sleep(quiet).await;
                if ws.send(Message::text("{\"view\":\"overview\"}")).await.is_err() {
                    e.store(true, Ordering::Relaxed);
                    return;
                }
                while !st.load(Ordering::Relaxed) {
                    match tokio::time::timeout(Duration::from_millis(100), ws.next()).await {
                        Err(_) => {}
                        Ok(Some(Ok(Message::Text(t)))) if t.as_str().contains("\"overview\"") => {
                            u.fetch_add(1, Ordering::Relaxed);
                        }
                        Ok(Some(Ok(Message::Close(_)))) | Ok(None) | Ok(Some(Err(_))) => {
                            e.store(true, Ordering::Relaxed);
                            return;
                        }
                        Ok(Some(Ok(_))) => {}
                    }
                }
                let _ = ws.close(None).await;
            });
        });
        ready_rx
            .recv_timeout(Duration::from_secs(10))
            .expect("the WebSocket opens");
        Watcher {
            updates,
            ended,
            stop,
            thread: Some(thread),
        }
    }

    fn updates(&self) -> usize {
        self.updates.load(Ordering::Relaxed)
    }

    fn ended(&self) -> bool {
        self.ended.load(Ordering::Relaxed)
    }
}

impl Drop for Watcher {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

// ---------------------------------------------------------------- holders

/// Run as a child process by [`Holder::start`] (does nothing otherwise): opens the
/// connections it is told to, sends each the bytes it is told to, prints `held N
/// failed M`, holds them until its standard input closes, then lets them go.
#[test]
#[ignore = "a child process of twenty_thousand_idle_and_500_half_sent_connections_leave_a_client_its_page"]
fn hold_connections() {
    let Ok(to) = std::env::var("DASHBOARD_HOLD_TO") else {
        return;
    };
    let to: SocketAddrV4 = to.parse().unwrap();
    let count: u32 = std::env::var("DASHBOARD_HOLD_COUNT").unwrap().parse().unwrap();
    let first: Ipv4Addr = std::env::var("DASHBOARD_HOLD_FROM").unwrap().parse().unwrap();
    let spread: u32 = std::env::var("DASHBOARD_HOLD_SPREAD").unwrap().parse().unwrap();
    let send = std::env::var("DASHBOARD_HOLD_SEND").unwrap_or_default();
    let rate: f64 = std::env::var("DASHBOARD_HOLD_RATE").unwrap().parse().unwrap();
    raise_open_files();
    let mut held = Vec::with_capacity(count as usize);
    let mut failed = 0;
    let mut first_error = None;
    let start = Instant::now();
    for i in 0..count {
        let due = start + Duration::from_secs_f64(f64::from(i) / rate);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        match connect_from(source(first, spread, i), to) {
            Ok(mut s) => {
                if !send.is_empty() {
                    let _ = s.write_all(send.as_bytes());
                }
                held.push(s);
            }
            Err(e) => {
                failed += 1;
                first_error.get_or_insert(e);
            }
        }
    }
    println!(
        "held {} failed {failed} in {:.2} s {first_error:?}",
        held.len(),
        start.elapsed().as_secs_f64()
    );
    std::io::stdout().flush().unwrap();
    let mut rest = Vec::new();
    let _ = std::io::stdin().read_to_end(&mut rest);
    drop(held);
    println!("released");
}

/// A child process holding connections to the dashboard.
struct Holder {
    proc: Proc,
    out: Lines,
}

impl Holder {
    /// `count` connections to `to`, `rate` a second, from `spread` addresses from
    /// `from` (0: the system's choice), each sent `send`. (Loopback connects far faster
    /// than a server accepts: unpaced, the system's accept queue overflows and the
    /// client loses a second to each SYN retransmitted.)
    fn start(to: SocketAddr, count: u32, rate: u32, from: Ipv4Addr, spread: u32, send: &str) -> Self {
        let mut cmd = Command::new(std::env::current_exe().unwrap());
        cmd.args([
            "hold_connections",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env("DASHBOARD_HOLD_TO", to.to_string())
        .env("DASHBOARD_HOLD_COUNT", count.to_string())
        .env("DASHBOARD_HOLD_FROM", from.to_string())
        .env("DASHBOARD_HOLD_SPREAD", spread.to_string())
        .env("DASHBOARD_HOLD_SEND", send)
        .env("DASHBOARD_HOLD_RATE", rate.to_string())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null());
        let mut child = cmd.spawn().expect("starting a holder");
        let out = common::procs::collect(child.stdout.take().unwrap());
        Holder {
            proc: Proc(child),
            out,
        }
    }

    /// Waits until every connection is open (or failed); how many are held, in how
    /// long.
    fn held(&self) -> (u32, f64) {
        let mut line = None;
        wait_for("a holder's connections", Duration::from_secs(120), || {
            line = self
                .out
                .lock()
                .unwrap()
                .iter()
                .find_map(|l| l.find("held ").map(|at| l[at..].to_string()));
            line.is_some()
        });
        let line = line.unwrap();
        let words: Vec<&str> = line.split_whitespace().collect();
        let failed: u32 = words[3].parse().unwrap();
        assert_eq!(failed, 0, "every connection opens: {line}");
        (words[1].parse().unwrap(), words[5].parse().unwrap())
    }

    /// Lets the connections go and waits for the holder to end.
    fn release(mut self) {
        drop(self.proc.0.stdin.take());
        let _ = common::procs::wait_exit(&mut self.proc, Duration::from_secs(30));
    }
}

// ---------------------------------------------------------------- the process

fn rss_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap()
}

fn open_files(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd")).unwrap().count()
}

/// `ergostream dashboard` with `args`, on a free loopback port: it, its log, its
/// address.
fn start_process(prefix: &Prefix, args: &[&str]) -> (Proc, Lines, SocketAddr) {
    let mut all = vec!["dashboard", "--listen", "127.0.0.1:0", "--subject-id", "1"];
    all.extend_from_slice(args);
    let (p, _out, err) = spawn_collecting(&mut ergostream(prefix, &all));
    let mut addr = None;
    wait_for("the dashboard to listen", Duration::from_secs(30), || {
        addr = err.lock().unwrap().iter().find_map(|l| {
            l.split("ergostream dashboard: http://")
                .nth(1)
                .and_then(|u| u.split('/').next())
                .and_then(|a| a.parse().ok())
        });
        addr.is_some()
    });
    (p, err, addr.unwrap())
}

fn token_file(dir: &tempfile::TempDir, name: &str, text: &str, mode: u32) -> String {
    use std::os::unix::fs::PermissionsExt;
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).unwrap();
    path.to_string_lossy().into_owned()
}

/// The page with the token, on a connection of its own; how long it took.
fn timed_page(addr: SocketAddr) -> (Reply, Duration) {
    let start = Instant::now();
    let r = get(addr, &format!("/?token={TOKEN}"), &[]);
    (r, start.elapsed())
}

/// As [`timed_page`]; why not if the page did not come (within 10 s).
fn try_timed_page(addr: SocketAddr) -> Result<Duration, String> {
    let start = Instant::now();
    let at = |what: &str, e: std::io::Error| format!("{what} after {:?}: {e}", start.elapsed());
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(10)).map_err(|e| at("connect", e))?;
    s.set_read_timeout(Some(Duration::from_secs(10)))
        .map_err(|e| at("socket", e))?;
    let req = format!("GET /?token={TOKEN} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    s.write_all(req.as_bytes()).map_err(|e| at("send", e))?;
    let r = read_reply(&mut s).map_err(|e| at("reply", e))?;
    match r.status {
        200 => Ok(start.elapsed()),
        other => Err(format!("status {other}: {}", r.body)),
    }
}

#[test]
fn twenty_thousand_idle_and_500_half_sent_connections_leave_a_client_its_page_within_1_s() {
    let limit = raise_open_files();
    // Each holder needs its connections as open files; the dashboard its cap.
    const PER_HOLDER: u32 = 10_000;
    // Connections a second per holder (two at once).
    const RATE: u32 = 4000;
    assert!(
        limit >= PER_HOLDER as u64 + 200,
        "the open-file limit ({limit}) must allow a holder its {PER_HOLDER} connections"
    );
    let dir = tempfile::tempdir().unwrap();
    let file = token_file(&dir, "token", &format!("{TOKEN}\n"), 0o600);
    let prefix = Prefix::new("dlim_flood");
    let (p, log, addr) = start_process(&prefix, &["--token-file", &file]);
    let pid = p.0.id();

    let (r, first) = timed_page(addr);
    assert_eq!(r.status, 200, "{}", r.head);
    std::thread::sleep(Duration::from_millis(500));
    let (rss_before, files_before) = (rss_kib(pid), open_files(pid));
    // An admitted WebSocket, quiet at first, then watching the overview.
    let watcher = Watcher::start(addr, TOKEN, Duration::from_millis(200));

    // While the connections pile up, a client asks for its page now and then.
    let stop = Arc::new(AtomicBool::new(false));
    let during_flood = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut times = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                times.push(try_timed_page(addr));
                std::thread::sleep(Duration::from_millis(100));
            }
            times
        })
    };
    let flood_start = Instant::now();
    // 10 000 from 127.0.0.1 (as the client), 10 000 from 100 other addresses, then
    // 500 that stop in their request's head, from 50 more.
    let idle_one = Holder::start(addr, PER_HOLDER, RATE, Ipv4Addr::LOCALHOST, 0, "");
    let idle_many = Holder::start(addr, PER_HOLDER, RATE, Ipv4Addr::new(127, 0, 1, 1), 100, "");
    let (idle_a, idle_a_s) = idle_one.held();
    let (idle_b, idle_b_s) = idle_many.held();
    let idle = idle_a + idle_b;
    let half_sent = Holder::start(
        addr,
        500,
        RATE,
        Ipv4Addr::new(127, 0, 2, 1),
        50,
        &format!(
            "GET /?token={TOKEN} HTTP/1.1\r\nHost: {addr}\r\nUser-Agent: {}\r\n",
            "x".repeat(1000)
        ),
    );
    let (half, _) = half_sent.held();
    let flood_s = flood_start.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    let during_flood = during_flood.join().expect("pages while the connections pile up");
    std::thread::sleep(Duration::from_millis(500));

    // All held by the clients: the dashboard holds its cap at most, and serves.
    let (rss_held, files_held) = (rss_kib(pid), open_files(pid));
    let mut pages = Vec::new();
    for _ in 0..5 {
        let (r, t) = timed_page(addr);
        assert_eq!(r.status, 200, "{}", r.head);
        assert!(
            r.body.contains("<html") || r.body.contains("<!doctype"),
            "the page"
        );
        pages.push(t);
    }
    let worst = pages.iter().max().copied().unwrap();
    // Its scripts and WebSocket, with the cookie the page set.
    let (r, _) = timed_page(addr);
    let cookie = r
        .header("set-cookie")
        .expect("a cookie")
        .split(';')
        .next()
        .unwrap()
        .to_string();
    assert_eq!(get(addr, "/assets/common.js", &[("Cookie", &cookie)]).status, 200);
    let updates_held = watcher.updates();

    // After the deadline (10 s from connecting) the dashboard let them all go, though
    // the clients still hold them.
    let deadline_s = ConnectionLimits::default().head_timeout.as_secs_f64();
    let settle = Instant::now();
    let mut files_after_deadline = open_files(pid);
    while files_after_deadline > files_before + 8 && settle.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(200));
        files_after_deadline = open_files(pid);
    }
    let deadline_wait_s = settle.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_secs(2));
    let rss_after_deadline = rss_kib(pid);
    let updates_after = watcher.updates();
    let ws_ended = watcher.ended();
    drop(watcher);

    idle_one.release();
    idle_many.release();
    half_sent.release();
    std::thread::sleep(Duration::from_secs(3));
    let (rss_after, files_after) = (rss_kib(pid), open_files(pid));
    let (r, last) = timed_page(addr);
    assert_eq!(r.status, 200);
    let log_lines = log.lock().unwrap().clone();
    drop(p);

    let flood_failed: Vec<&String> = during_flood.iter().filter_map(|t| t.as_ref().err()).collect();
    let flood_worst = during_flood.iter().flatten().max().copied().unwrap_or_default();
    eprintln!(
        "dashboard under {idle} idle + {half} half-sent connections (opened in {flood_s:.1} s, \
         the idle ones in {idle_a_s:.1} s and {idle_b_s:.1} s at {RATE}/s each; cap {cap}):\n  \
         open files: {files_before} before, {files_held} with all held, {files_after_deadline} \
         {deadline_wait_s:.1} s later (deadline {deadline_s} s), {files_after} after release\n  \
         RSS: {rss_before} KiB before, {rss_held} KiB with all held, {rss_after_deadline} KiB \
         after the deadline, {rss_after} KiB after release\n  \
         page: {first:?} before; {n} pages while they piled up, worst {flood_worst:?}, \
         failed: {flood_failed:?}; \
         with all held {pages:?} (worst {worst:?}); after {last:?}\n  \
         WebSocket updates: {updates_held} by then, {updates_after} at the end, ended: {ws_ended}",
        cap = ConnectionLimits::default().max,
        n = during_flood.len(),
    );

    assert_eq!(idle, 2 * PER_HOLDER);
    assert_eq!(half, 500);
    assert!(worst < Duration::from_secs(1), "the page within 1 s: {pages:?}");
    let cap = ConnectionLimits::default().max;
    assert!(
        files_held <= files_before + cap + 64,
        "{files_held} files held (cap {cap}, {files_before} before)"
    );
    assert!(
        files_after_deadline <= files_before + 8,
        "the dashboard let the connections go after its deadline: {files_after_deadline} files"
    );
    assert!(!ws_ended, "the admitted WebSocket stays open");
    assert!(updates_after > updates_held, "and keeps getting updates");
    assert!(
        rss_after <= rss_held.max(rss_before + 4096),
        "memory comes back down: {rss_after} KiB after, {rss_held} KiB with all held"
    );
    assert!(
        !log_lines.iter().any(|l| l.contains("accepting a connection")),
        "the dashboard never ran out of files: {log_lines:?}"
    );
}

// ---------------------------------------------------------------- in-process

#[test]
fn idle_half_sent_and_oversized_requests_are_closed_after_their_deadlines_websockets_are_not() {
    let mut c = config(&[1]);
    c.token = Some(TOKEN.into());
    c.connections.head_timeout = Duration::from_secs(1);
    c.connections.idle_timeout = Duration::from_secs(2);
    let d = start(Arc::new(Prefix::new("dlim_deadlines")), c);
    let bearer = format!("Bearer {TOKEN}");

    // A WebSocket that says nothing for longer than every deadline.
    let watcher = Watcher::start(d.addr, TOKEN, Duration::from_millis(3500));

    let mut idle = TcpStream::connect(d.addr).unwrap();
    let mut half = TcpStream::connect(d.addr).unwrap();
    half.write_all(
        format!(
            "GET / HTTP/1.1\r\nHost: {}\r\nAuthorization: {bearer}\r\n",
            d.addr
        )
        .as_bytes(),
    )
    .unwrap();
    let mut dribble = TcpStream::connect(d.addr).unwrap();
    dribble.write_all(b"GET / HTTP/1.1\r\n").unwrap();
    let t = closed_after(&mut idle, Duration::from_secs(5)).expect("an idle connection is closed");
    assert!(t >= Duration::from_millis(800), "not before its deadline: {t:?}");
    assert!(
        closed_after(&mut half, Duration::from_secs(1)).is_some(),
        "a half-sent request is closed"
    );
    assert!(closed_after(&mut dribble, Duration::from_secs(1)).is_some());

    // A head larger than 16 KiB is cut at once.
    let mut big = TcpStream::connect(d.addr).unwrap();
    let _ = big.write_all(format!("GET / HTTP/1.1\r\nX-Big: {}", "y".repeat(20_000)).as_bytes());
    let t = closed_after(&mut big, Duration::from_secs(5)).expect("an oversized head is cut");
    assert!(t < Duration::from_millis(800), "{t:?}");

    // Without the token: 401, and the connection closes.
    let mut anon = TcpStream::connect(d.addr).unwrap();
    send_get(&mut anon, d.addr, "/", &[]);
    let r = read_reply(&mut anon).unwrap();
    assert_eq!(r.status, 401);
    assert_eq!(r.header("connection"), Some("close"));
    assert!(closed_after(&mut anon, Duration::from_millis(500)).is_some());

    // Admitted and kept alive: serves its requests, is closed once idle for 2 s.
    let mut kept = TcpStream::connect(d.addr).unwrap();
    kept.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    for _ in 0..3 {
        send_get(&mut kept, d.addr, "/api/subjects", &[("Authorization", &bearer)]);
        assert_eq!(read_reply(&mut kept).unwrap().status, 200);
        std::thread::sleep(Duration::from_millis(1200)); // past the head deadline
    }
    let t = closed_after(&mut kept, Duration::from_secs(5)).expect("an idle kept-alive connection is closed");
    assert!(t >= Duration::from_millis(500), "{t:?}");

    // The WebSocket outlived them all, then asked for the overview and gets it.
    wait_for("the quiet WebSocket's updates", Duration::from_secs(10), || {
        watcher.updates() > 0 || watcher.ended()
    });
    assert!(!watcher.ended(), "a WebSocket has no idle deadline");
}

#[test]
fn beyond_the_cap_waiting_connections_make_room_and_admitted_ones_are_kept() {
    let mut c = config(&[1]);
    c.token = Some(TOKEN.into());
    c.connections = ConnectionLimits::new(16); // 4 kept for admitted, 4 waiting per source
    let d = start(Arc::new(Prefix::new("dlim_cap")), c);
    let bearer = format!("Bearer {TOKEN}");
    let admitted = |n: usize| -> Vec<TcpStream> {
        (0..n)
            .map(|_| {
                let mut s = TcpStream::connect(d.addr).unwrap();
                s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
                send_get(&mut s, d.addr, "/api/subjects", &[("Authorization", &bearer)]);
                assert_eq!(read_reply(&mut s).unwrap().status, 200);
                s
            })
            .collect()
    };
    let mut kept = admitted(5);

    // 100 that send nothing, from 100 addresses: 11 slots are left, so 89 are closed.
    let to = v4(d.addr);
    let mut idle: Vec<TcpStream> = (0..100)
        .map(|i| connect_from(source(Ipv4Addr::new(127, 0, 3, 1), 100, i), to).unwrap())
        .collect();
    std::thread::sleep(Duration::from_millis(300));
    let states: Vec<bool> = idle.iter_mut().map(is_closed).collect();
    eprintln!(
        "{:?}",
        states
            .iter()
            .enumerate()
            .filter(|(_, c)| !**c)
            .map(|(i, _)| i)
            .collect::<Vec<_>>()
    );
    let closed = states.iter().filter(|&&c| c).count();
    assert_eq!(closed, 89, "the oldest waiting connections made room");
    assert!(!is_closed(&mut idle[99]), "the newest is kept");
    // From one address, 4 wait at most: its oldest makes room.
    let mut same: Vec<TcpStream> = (0..6)
        .map(|_| connect_from(Some(Ipv4Addr::new(127, 0, 4, 1)), to).unwrap())
        .collect();
    std::thread::sleep(Duration::from_millis(200));
    let closed: Vec<bool> = same.iter_mut().map(is_closed).collect();
    assert_eq!(closed, [true, true, false, false, false, false]);

    // The admitted connections still serve, and a new client gets its page.
    for s in &mut kept {
        send_get(s, d.addr, "/api/subjects", &[("Authorization", &bearer)]);
        assert_eq!(read_reply(s).unwrap().status, 200);
    }
    assert_eq!(get(d.addr, "/", &[("Authorization", &bearer)]).status, 200);

    // Every slot admitted: a new connection is refused at once, with a 503.
    kept.extend(admitted(11));
    let mut refused = TcpStream::connect(d.addr).unwrap();
    refused.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let r = read_reply(&mut refused).expect("a refusal");
    assert_eq!(r.status, 503, "{}", r.head);
    assert!(closed_after(&mut refused, Duration::from_secs(1)).is_some());
    // One admitted connection goes: there is room again.
    drop(kept.pop());
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(get(d.addr, "/", &[("Authorization", &bearer)]).status, 200);
}

// ---------------------------------------------------------------- the token

#[test]
fn the_bearer_scheme_is_case_insensitive_and_every_allowed_character_survives_the_cookie() {
    let token = "Ab0._~+/=-Zz9._~+/=-";
    let mut c = config(&[1]);
    c.token = Some(token.into());
    let d = start(Arc::new(Prefix::new("dlim_scheme")), c);
    for scheme in ["Bearer", "bearer", "BEARER", "bEaReR"] {
        let auth = format!("{scheme} {token}");
        let r = get(d.addr, "/api/subjects", &[("Authorization", &auth)]);
        assert_eq!(r.status, 200, "{scheme}: {}", r.body);
    }
    assert_eq!(
        get(
            d.addr,
            "/api/subjects",
            &[("Authorization", &format!("Basic {token}"))]
        )
        .status,
        401
    );
    // Opened with ?token=: the cookie it sets carries the token to the scripts and the
    // WebSocket; a percent-encoded token works too.
    for query in [
        token.to_string(),
        token.replace('+', "%2B").replace('/', "%2F").replace('=', "%3D"),
    ] {
        let r = get(d.addr, &format!("/?token={query}"), &[]);
        assert_eq!(r.status, 200, "?token={query}");
        let cookie = r.header("set-cookie").expect("a cookie");
        let pair = cookie.split(';').next().unwrap();
        assert_eq!(pair, format!("ergostream_token={token}"));
        assert_eq!(
            get(d.addr, "/assets/overview.js", &[("Cookie", pair)]).status,
            200
        );
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let mut req = format!("ws://{}/ws", d.addr).into_client_request().unwrap();
            req.headers_mut().insert("Cookie", pair.parse().unwrap());
            let (mut ws, _) = tokio_tungstenite::connect_async(req)
                .await
                .expect("the WebSocket opens with the cookie");
            ws.send(Message::text("{\"view\":\"overview\"}")).await.unwrap();
            let m = tokio::time::timeout(Duration::from_secs(10), ws.next())
                .await
                .expect("a message")
                .expect("the socket stays open")
                .expect("a message");
            assert!(m.to_text().unwrap().contains("hello"), "{m:?}");
        });
    }
}

#[test]
fn a_token_a_cookie_would_not_carry_is_refused_naming_the_allowed_characters() {
    for bad in [
        "abcdefgh;ijklmnopq",
        "abcdefgh ijklmnopq",
        "abcdefgh,ijklmnopq",
        "abcdefgh\"ijklmnop",
        "abcdéfghijklmnopqr",
    ] {
        let e = check_token(bad).unwrap_err().to_string();
        assert!(e.contains("A-Z a-z 0-9 . _ ~ + / = -"), "{bad}: {e}");
    }
    assert!(check_token("short")
        .unwrap_err()
        .to_string()
        .contains("at least 16"));
    check_token("Ab0._~+/=-Zz9._~+/=-").unwrap();

    let dir = tempfile::tempdir().unwrap();
    let prefix = Prefix::new("dlim_badtoken");
    let file = token_file(&dir, "semicolon", "abcdefgh;ijklmnopqrst\n", 0o600);
    let (ok, err) = output(
        &prefix,
        &["dashboard", "--subject-id", "1", "--token-file", &file],
    );
    assert!(!ok, "refused");
    assert!(
        err.contains(&file) && err.contains("';'") && err.contains("A-Z a-z 0-9 . _ ~ + / = -"),
        "{err}"
    );
    let (ok, err) = output(
        &prefix,
        &[
            "dashboard",
            "--subject-id",
            "1",
            "--token",
            "abcdefgh;ijklmnopqrst",
        ],
    );
    assert!(!ok, "refused");
    assert!(err.contains("--token") && err.contains("';'"), "{err}");
}

#[test]
fn an_empty_token_file_is_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = Prefix::new("dlim_empty");
    for (name, text) in [
        ("empty", ""),
        ("blank", "  \n"),
        ("newline", "\nsecond-line-token-0123\n"),
    ] {
        let file = token_file(&dir, name, text, 0o600);
        for listen in ["127.0.0.1:0", "0.0.0.0:0"] {
            let (ok, err) = output(
                &prefix,
                &[
                    "dashboard",
                    "--listen",
                    listen,
                    "--subject-id",
                    "1",
                    "--token-file",
                    &file,
                ],
            );
            assert!(!ok, "{name} on {listen}: refused");
            assert!(
                err.contains(&file) && err.contains("empty"),
                "{name} on {listen}: {err}"
            );
            assert!(!err.contains("a token is required"), "{err}");
        }
    }
}

#[test]
fn a_token_file_other_users_can_read_is_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = Prefix::new("dlim_readable");
    for (mode, warned) in [(0o644, true), (0o640, true), (0o600, false), (0o400, false)] {
        let file = token_file(&dir, &format!("token{mode:o}"), &format!("{TOKEN}\n"), mode);
        let (p, log, addr) = start_process(&prefix, &["--token-file", &file]);
        assert_eq!(
            get(addr, "/", &[("Authorization", &format!("Bearer {TOKEN}"))]).status,
            200
        );
        drop(p);
        let lines = log.lock().unwrap().clone();
        let warning = lines
            .iter()
            .find(|l| l.starts_with("warning:") && l.contains(&file) && l.contains("other users"));
        assert_eq!(warning.is_some(), warned, "mode {mode:o}: {lines:?}");
        if let Some(w) = warning {
            assert!(
                w.contains(&format!("{mode:03o}")) && w.contains("chmod 600"),
                "{w}"
            );
        }
    }
}

/// `ergostream dashboard args` with an open-file limit of `files` (soft and hard).
fn with_open_files(prefix: &Prefix, args: &[&str], files: u64) -> Command {
    use std::os::unix::process::CommandExt;
    let mut cmd = ergostream(prefix, args);
    // SAFETY: only setrlimit, async-signal-safe, between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            let lim = libc::rlimit {
                rlim_cur: files,
                rlim_max: files,
            };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    cmd
}

#[test]
fn a_low_open_file_limit_lowers_the_cap_and_says_so_or_is_refused() {
    let prefix = Prefix::new("dlim_nofile");
    let args = ["dashboard", "--listen", "127.0.0.1:0", "--subject-id", "1"];
    let (p, _out, err) = spawn_collecting(&mut with_open_files(&prefix, &args, 400));
    let mut addr = None;
    wait_for("the dashboard to listen", Duration::from_secs(30), || {
        addr = err.lock().unwrap().iter().find_map(|l| {
            l.split("ergostream dashboard: http://")
                .nth(1)
                .and_then(|u| u.split('/').next())
                .and_then(|a| a.parse::<SocketAddr>().ok())
        });
        addr.is_some()
    });
    assert_eq!(get(addr.unwrap(), "/", &[]).status, 200);
    drop(p);
    let lines = err.lock().unwrap().clone();
    assert!(
        lines
            .iter()
            .any(|l| l.contains("--max-connections 1024") && l.contains("holding at most")),
        "{lines:?}"
    );

    let mut refused = Proc(
        with_open_files(&prefix, &args, 100)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let status = common::procs::wait_exit(&mut refused, Duration::from_secs(30));
    let mut text = String::new();
    refused
        .0
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut text)
        .unwrap();
    assert!(!status.success(), "refused");
    assert!(text.contains("RLIMIT_NOFILE") && text.contains("100"), "{text}");
}
