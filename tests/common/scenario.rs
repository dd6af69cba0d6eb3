//! The multi-process scenario of the service's tests: `ergostream run` with the test's
//! own iceoryx2 prefix, clients of its topics (`subscribe`, `record`, a Python client),
//! sources (`simulate`, `replay`) run to their end, then SIGTERM to the clients and the
//! service, each of which must exit cleanly. Every process is killed when the scenario
//! is dropped, so a failing test leaves none behind.
//!
//! ```ignore
//! let prefix = Prefix::new("mytest");
//! let mut s = Scenario::run(&prefix, &["--subject-id", "5"]);
//! let loads = s.subscribe(&["loads", "--subject", "5", "--format", "jsonl", "--count", "200"]);
//! s.wait_ready();
//! s.simulate(&["--first-subject", "5", "--count", "300"]);
//! s.wait_done(loads);
//! let log = s.stop();
//! let frames: Vec<LoadFrame> = s[loads].json();
//! ```

use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use ergostream_proto::LoadFrame;
use serde::de::DeserializeOwned;

use super::procs::{
    ergostream, sigterm, spawn_collecting, start_run, subscribed, wait_exit, wait_for, Lines, Prefix, Proc,
};

/// How long a process of a scenario may take to end by itself (a source, a client
/// with `--count`), and after SIGTERM.
const EXIT: Duration = Duration::from_secs(30);
const STOP: Duration = Duration::from_secs(20);

/// A process of a scenario and the lines it printed.
pub struct Started {
    pub proc: Proc,
    pub out: Lines,
    pub err: Lines,
    /// A client that says when it has subscribed.
    reads: bool,
}

impl Started {
    /// Its standard output so far.
    pub fn lines(&self) -> Vec<String> {
        self.out.lock().unwrap().clone()
    }

    /// Its standard output so far, a JSON value a line (`--format jsonl`).
    pub fn json<T: DeserializeOwned>(&self) -> Vec<T> {
        self.out
            .lock()
            .unwrap()
            .iter()
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
            .collect()
    }

    /// Its standard error so far (the service's log).
    pub fn log(&self) -> String {
        self.err.lock().unwrap().join("\n")
    }

    /// Lines of its standard error containing `needle`.
    pub fn count(&self, needle: &str) -> usize {
        self.err
            .lock()
            .unwrap()
            .iter()
            .filter(|l| l.contains(needle))
            .count()
    }

    /// Waits until it ends by itself, which it must do cleanly, and its last lines are
    /// collected.
    pub fn wait_done(&mut self) {
        self.wait_clean_exit(EXIT);
    }

    /// SIGTERM, unless it has ended; it must end cleanly.
    pub fn stop(&mut self) {
        if self.proc.0.try_wait().unwrap().is_none() {
            sigterm(&self.proc);
        }
        self.wait_clean_exit(STOP);
    }

    /// Waits up to `timeout` for its exit, which must be clean, and its last lines.
    pub fn wait_clean_exit(&mut self, timeout: Duration) {
        let status = wait_exit(&mut self.proc, timeout);
        std::thread::sleep(Duration::from_millis(100));
        assert!(status.success(), "{status}: {}", self.log());
    }
}

/// A client or source of a [`Scenario`]: `scenario[client]` is its [`Started`].
#[derive(Debug, Clone, Copy)]
pub struct Client(usize);

pub struct Scenario<'p> {
    pub prefix: &'p Prefix,
    service: Option<Started>,
    clients: Vec<Started>,
}

impl<'p> Scenario<'p> {
    /// Processes on `prefix` without a service (`simulate` straight to `subscribe`).
    pub fn new(prefix: &'p Prefix) -> Self {
        Scenario {
            prefix,
            service: None,
            clients: Vec::new(),
        }
    }

    /// `ergostream run args`, once it waits for the N-pose of every `--subject-id` in
    /// `args` (of one subject at least).
    pub fn run(prefix: &'p Prefix, args: &[&str]) -> Self {
        let (proc, err) = start_run(prefix, args);
        Scenario {
            service: Some(Started {
                proc,
                out: Lines::default(),
                err,
                reads: false,
            }),
            ..Scenario::new(prefix)
        }
    }

    /// The service (`run`), its log in `err`.
    pub fn service(&self) -> &Started {
        self.service.as_ref().expect("a scenario with `run`")
    }

    pub fn service_mut(&mut self) -> &mut Started {
        self.service.as_mut().expect("a scenario with `run`")
    }

    /// Lines of the service's log containing `needle`.
    pub fn log_count(&self, needle: &str) -> usize {
        self.service().count(needle)
    }

    /// Waits until the service's log holds more than `n` lines containing `needle`.
    pub fn wait_log(&self, needle: &str, n: usize) {
        wait_for(needle, EXIT, || self.log_count(needle) > n);
    }

    fn add(&mut self, cmd: &mut Command, reads: bool) -> Client {
        let (proc, out, err) = spawn_collecting(cmd);
        self.clients.push(Started {
            proc,
            out,
            err,
            reads,
        });
        Client(self.clients.len() - 1)
    }

    /// `ergostream subscribe args`.
    pub fn subscribe(&mut self, args: &[&str]) -> Client {
        let all: Vec<&str> = ["subscribe"].iter().chain(args).copied().collect();
        self.add(&mut ergostream(self.prefix, &all), true)
    }

    /// Another client that says when it has subscribed (`record`, ...).
    pub fn client(&mut self, cmd: &mut Command) -> Client {
        self.add(cmd, true)
    }

    /// `examples/python/<script> args --prefix <the prefix>` in the tests' Python.
    pub fn python(&mut self, script: &str, args: &[&str]) -> Client {
        let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples/python")
            .join(script);
        let mut cmd = super::python::python();
        cmd.arg(script).args(args).args(["--prefix", &self.prefix.0]);
        self.add(&mut cmd, true)
    }

    /// Any other process, in the background.
    pub fn spawn(&mut self, cmd: &mut Command) -> Client {
        self.add(cmd, false)
    }

    /// `ergostream args` in the background: a source (`simulate`, `replay`).
    pub fn start(&mut self, args: &[&str]) -> Client {
        self.spawn(&mut ergostream(self.prefix, args))
    }

    /// `simulate` of `subject` standing in the N-pose for `frames` frames at twice real
    /// time, in a suit made from `seed` (its sensors' mounting errors, up to 10°, and the
    /// direction the subject faces), in the background.
    pub fn stand(&mut self, subject: u32, seed: u64, frames: u32) -> Client {
        let (subject, seed, frames) = (subject.to_string(), seed.to_string(), frames.to_string());
        self.start(&[
            "simulate",
            "--first-subject",
            &subject,
            "--task",
            "stand",
            "--seed",
            &seed,
            "--count",
            &frames,
            "--speed",
            "2",
        ])
    }

    /// Waits until every client has subscribed.
    pub fn wait_ready(&self) {
        wait_for("the clients to subscribe", Duration::from_secs(20), || {
            self.clients
                .iter()
                .filter(|c| c.reads)
                .all(|c| subscribed(&c.err))
        });
    }

    /// `ergostream args` to its end, which must be clean: a source.
    pub fn feed(&mut self, args: &[&str]) {
        let c = self.start(args);
        self.wait_done(c);
    }

    /// `ergostream simulate args` to its end.
    pub fn simulate(&mut self, args: &[&str]) {
        let all: Vec<&str> = ["simulate"].iter().chain(args).copied().collect();
        self.feed(&all);
    }

    /// Waits until `client` ends by itself (`--count`), cleanly.
    pub fn wait_done(&mut self, client: Client) {
        self[client].wait_done();
    }

    /// Stops the clients still running, then the service (SIGTERM, in the order they
    /// started); each must end cleanly. Returns the service's log.
    pub fn stop(&mut self) -> String {
        self.clients.iter_mut().for_each(Started::stop);
        let Some(service) = self.service.as_mut() else {
            return String::new();
        };
        service.stop();
        service.log()
    }
}

impl std::ops::Index<Client> for Scenario<'_> {
    type Output = Started;
    fn index(&self, c: Client) -> &Started {
        &self.clients[c.0]
    }
}

impl std::ops::IndexMut<Client> for Scenario<'_> {
    fn index_mut(&mut self, c: Client) -> &mut Started {
        &mut self.clients[c.0]
    }
}

/// Load frames of one subject received in the test's process (no formatting, so it
/// keeps up on a busy machine), from when it returns until [`Loads::finish`].
pub struct Loads {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Vec<LoadFrame>>>,
}

impl Loads {
    pub fn receive(prefix: &Prefix, subject: u32) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready, subscribed) = std::sync::mpsc::channel();
        let mut settings = ergostream::ipc::IpcSettings::new(None, Some(&prefix.0)).unwrap();
        settings.handle_signals = false;
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let node = settings.node("test-loads").unwrap();
            let sub = ergostream::ipc::StreamSubscriber::<LoadFrame>::new(
                &node,
                ergostream_proto::Topic::Loads,
                subject,
            )
            .unwrap();
            ready.send(()).unwrap();
            let mut frames = Vec::new();
            loop {
                let stopping = flag.load(Ordering::Relaxed);
                while let Some(f) = sub.receive().unwrap() {
                    frames.push(f);
                }
                if stopping {
                    return frames;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        subscribed.recv().unwrap();
        Loads {
            stop,
            thread: Some(thread),
        }
    }

    /// Everything received.
    pub fn finish(mut self) -> Vec<LoadFrame> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().unwrap().join().unwrap()
    }
}

impl Drop for Loads {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}
