//! Child processes and iceoryx2 prefixes for multi-process tests.

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, Command};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A child process that is killed and reaped when dropped.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A unique iceoryx2 prefix; its files are removed when dropped.
pub struct Prefix(pub String);

impl Prefix {
    pub fn new(test: &str) -> Self {
        Prefix(format!("es{}_{test}_", std::process::id()))
    }
    /// Shared-memory segments of this prefix other than iceoryx2's per-prefix
    /// management segment (which outlives its processes by design).
    pub fn leftovers(&self) -> Vec<String> {
        std::fs::read_dir("/dev/shm")
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.starts_with(&self.0) && !n.ends_with("global_mgmt"))
                    .collect()
            })
            .unwrap_or_default()
    }
}

impl Drop for Prefix {
    fn drop(&mut self) {
        for dir in ["/dev/shm", "/tmp/iceoryx2/nodes", "/tmp/iceoryx2/services"] {
            if let Ok(entries) = std::fs::read_dir(dir) {
                for e in entries.flatten() {
                    if e.file_name().to_string_lossy().starts_with(&self.0) {
                        let p = e.path();
                        let _ = std::fs::remove_dir_all(&p).or_else(|_| std::fs::remove_file(&p));
                    }
                }
            }
        }
    }
}

pub fn ergostream(prefix: &Prefix, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ergostream"));
    c.args(args).env("ERGOSTREAM_IPC_PREFIX", &prefix.0);
    c
}

/// Lines a child printed, collected in the background.
pub type Lines = Arc<Mutex<Vec<String>>>;

/// Starts `cmd` with its standard output and error collected in the background.
pub fn spawn_collecting(cmd: &mut Command) -> (Proc, Lines, Lines) {
    let mut child = cmd
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("starting {cmd:?}: {e}"));
    let out = collect(child.stdout.take().unwrap());
    let err = collect(child.stderr.take().unwrap());
    (Proc(child), out, err)
}

/// Collects a child's output lines in the background.
pub fn collect(stream: impl std::io::Read + Send + 'static) -> Arc<Mutex<Vec<String>>> {
    let lines = Arc::new(Mutex::new(Vec::new()));
    let sink = lines.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines().map_while(Result::ok) {
            sink.lock().unwrap().push(line);
        }
    });
    lines
}

pub fn wait_for(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

pub fn subscribed(lines: &Arc<Mutex<Vec<String>>>) -> bool {
    lines
        .lock()
        .unwrap()
        .iter()
        .any(|l| l.contains("subscribed, waiting for frames"))
}

pub fn wait_exit(child: &mut Proc, timeout: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.0.try_wait().unwrap() {
            return status;
        }
        assert!(start.elapsed() < timeout, "process did not exit in {timeout:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Asks a child to stop as a service manager would.
pub fn sigterm(p: &Proc) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(p.0.id() as libc::pid_t, libc::SIGTERM);
    }
}

/// Starts `ergostream run` for one subject and waits until it serves; returns the
/// process and its log.
pub fn start_service(prefix: &Prefix, subject: u32) -> (Proc, Lines) {
    start_service_with(prefix, subject, &[])
}

/// As [`start_service`], with `extra` arguments for `run`.
pub fn start_service_with(prefix: &Prefix, subject: u32, extra: &[&str]) -> (Proc, Lines) {
    let id = subject.to_string();
    let args: Vec<&str> = ["--subject-id", &id].iter().chain(extra).copied().collect();
    start_run(prefix, &args)
}

/// Starts `ergostream run args` and waits until it waits for the N-pose of every
/// `--subject-id` in `args` (of one subject at least); returns the process and its log.
pub fn start_run(prefix: &Prefix, args: &[&str]) -> (Proc, Lines) {
    let subjects = args.iter().filter(|a| **a == "--subject-id").count().max(1);
    let all: Vec<&str> = ["run"].iter().chain(args).copied().collect();
    let mut run = Proc(
        ergostream(prefix, &all)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let log = collect(run.0.stderr.take().unwrap());
    wait_for("the service to start", Duration::from_secs(30), || {
        log.lock()
            .unwrap()
            .iter()
            .filter(|l| l.contains("waiting for a still N-pose"))
            .count()
            >= subjects
    });
    (run, log)
}

/// Starts the bridge on a free loopback port; returns it, its output and the port.
pub fn start_bridge(prefix: &Prefix, args: &[&str]) -> (Proc, Lines, Lines, SocketAddr) {
    let mut all = vec!["bridge", "mvn", "--listen", "127.0.0.1:0"];
    all.extend_from_slice(args);
    let (p, out, err) = spawn_collecting(&mut ergostream(prefix, &all));
    let mut addr = None;
    wait_for("the bridge to listen", Duration::from_secs(20), || {
        addr = err.lock().unwrap().iter().find_map(|l| {
            l.split("listening on udp ")
                .nth(1)
                .and_then(|a| a.split_whitespace().next())
                .and_then(|a| a.parse().ok())
        });
        addr.is_some()
    });
    (p, out, err, addr.unwrap())
}

/// Runs `ergostream args` (its output discarded) until it exits, within 30 s; whether it
/// succeeded, and its standard error.
pub fn output(prefix: &Prefix, args: &[&str]) -> (bool, String) {
    let mut p = Proc(
        ergostream(prefix, args)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let status = wait_exit(&mut p, Duration::from_secs(30));
    let mut err = String::new();
    std::io::Read::read_to_string(p.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    (status.success(), err)
}
