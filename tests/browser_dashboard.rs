//! The dashboard in headless Chromium, end to end with real processes: simulator →
//! service → dashboard → browser. The page goes live; the compression it displays is
//! the value the `loads` topic carried for the frame it names; an alert the service
//! raises shows on the page within 500 ms; the stick figure's hip angle changes during
//! the lifts; screenshots of both pages are saved. With 50 subjects the subject page
//! still takes at least 20 updates a second. (The HTML report: browser_report.rs.)
//!
//! Needs `node`, Debian's `chromium` and `npm ci` in tests/browser (`.ci/run` installs
//! them); without them the tests say so and pass.

mod common;

use std::collections::HashMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use common::browser::{browser_dir, missing_browser, out_dir};
use common::procs::{ergostream, spawn_collecting, wait_for, Lines, Prefix, Proc};
use common::scenario::{Client, Scenario};
use ergostream::ipc::{IpcSettings, StreamSubscriber};
use ergostream_proto::{AlertEvent, LoadFrame, Topic};

fn wall_ms() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
        * 1e3
}

/// What the test's own subscriber saw: compression by sequence, and each alert start
/// with the wall-clock time it arrived.
#[derive(Default)]
struct Seen {
    compression: HashMap<u64, f64>,
    alert_starts: Vec<(u64, f64)>,
}

/// Reads subject `subject`'s loads and alerts in a thread until dropped.
struct Watcher {
    seen: Arc<Mutex<Seen>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Watcher {
    fn start(prefix: &Prefix, subject: u32) -> Self {
        let seen = Arc::new(Mutex::new(Seen::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let settings = IpcSettings::new(None, Some(&prefix.0)).unwrap();
        let (s, st) = (seen.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let node = settings.node("dashboard-browser-watcher").unwrap();
            let loads = StreamSubscriber::<LoadFrame>::new(&node, Topic::Loads, subject).unwrap();
            let alerts = StreamSubscriber::<AlertEvent>::new(&node, Topic::Alerts, subject).unwrap();
            while !st.load(Ordering::Relaxed) {
                while let Ok(Some(f)) = loads.receive() {
                    s.lock()
                        .unwrap()
                        .compression
                        .insert(f.sequence, f.l5s1_compression_n);
                }
                while let Ok(Some(a)) = alerts.receive() {
                    if a.phase == 1 {
                        s.lock().unwrap().alert_starts.push((a.start_ns, wall_ms()));
                    }
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        Watcher {
            seen,
            stop,
            thread: Some(thread),
        }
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

/// Starts `dashboard` on a free loopback port; returns it and its address.
fn start_dashboard(prefix: &Prefix, subjects: &[u32]) -> (Proc, Lines, String) {
    let mut args = vec!["dashboard".to_string(), "--listen".into(), "127.0.0.1:0".into()];
    for s in subjects {
        args.extend(["--subject-id".into(), s.to_string()]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (p, _out, err) = spawn_collecting(&mut ergostream(prefix, &args));
    let mut url = None;
    wait_for("the dashboard to listen", Duration::from_secs(20), || {
        url = err.lock().unwrap().iter().find_map(|l| {
            l.split("ergostream dashboard: ")
                .nth(1)
                .and_then(|u| u.split_whitespace().next())
                .map(|u| u.trim_end_matches('/').to_string())
        });
        url.is_some()
    });
    (p, err, url.unwrap())
}

/// CPU time of process `pid` so far, s (utime + stime of /proc/<pid>/stat).
pub fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let after = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    // SAFETY: sysconf has no memory effects.
    ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
}

fn run_browser(url: &str, subjects: usize, watch_s: u32, out: &Path) -> serde_json::Value {
    let output = Command::new("node")
        .current_dir(browser_dir())
        .args(["dashboard.mjs", "--url", url, "--subject", "1"])
        .args([
            "--watch-s",
            &watch_s.to_string(),
            "--subjects",
            &subjects.to_string(),
        ])
        .arg("--out")
        .arg(out)
        .stderr(Stdio::inherit())
        .output()
        .expect("node runs");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "the browser script failed: {stdout}");
    serde_json::from_str(stdout.lines().last().unwrap_or("")).unwrap_or_else(|e| panic!("{e}: {stdout}"))
}

/// The paper tasks with typical noise for `subjects` subjects from 1, in the background.
fn simulate(s: &mut Scenario, subjects: u32) -> Client {
    let n = subjects.to_string();
    s.start(&[
        "simulate",
        "--task",
        "paper-tasks",
        "--noise",
        "typical",
        "--first-subject",
        "1",
        "--subjects",
        &n,
    ])
}

#[test]
fn the_page_shows_the_service_live() {
    if let Some(why) = missing_browser() {
        eprintln!("SKIPPED: the headless-browser test needs {why}");
        return;
    }
    let prefix = Prefix::new("dash_e2e");
    let mut s = Scenario::run(&prefix, &["--subject-id", "1"]);
    let watcher = Watcher::start(&prefix, 1);
    let (dashboard, _dash_log, url) = start_dashboard(&prefix, &[1]);
    simulate(&mut s, 1);
    let out = out_dir("dashboard-e2e");
    let cpu0 = cpu_s(dashboard.0.id());
    let t0 = std::time::Instant::now();
    let r = run_browser(&url, 1, 25, &out);
    let cpu = (cpu_s(dashboard.0.id()) - cpu0) / t0.elapsed().as_secs_f64();
    eprintln!("browser: {r}");
    eprintln!(
        "dashboard CPU over the run, 1 subject: {:.1} % of a core",
        cpu * 100.0
    );

    assert_eq!(r["foreign_requests"].as_array().unwrap().len(), 0, "{r}");
    assert_eq!(r["console_errors"].as_array().unwrap().len(), 0, "{r}");
    assert!(r["live_after_ms"].as_f64().is_some(), "the page went live");

    // The compression shown is the loads topic's for the frame the page names.
    let seen = watcher.seen.lock().unwrap();
    let shown = r["compression"].as_array().unwrap();
    assert!(shown.len() >= 50, "{} distinct frames shown", shown.len());
    let mut compared = 0;
    for s in shown {
        let seq = s["sequence"].as_u64().unwrap();
        let value = s["value"].as_f64().unwrap();
        let Some(&truth) = seen.compression.get(&seq) else {
            continue;
        };
        assert!(
            (truth - value).abs() <= 0.5 + 1e-9,
            "frame {seq}: page shows {value} N, the loads topic carried {truth} N"
        );
        compared += 1;
    }
    assert!(
        compared >= shown.len() * 9 / 10,
        "{compared} of {} compared",
        shown.len()
    );

    // Alerts raised while the page watched appear within 500 ms.
    let live_ms = r["live_ms"].as_f64().unwrap();
    let rows: HashMap<u64, f64> = r["alerts"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|a| Some((a["start_ns"].as_str()?.parse().ok()?, a["shown_ms"].as_f64()?)))
        .collect();
    let mut checked = 0;
    for &(start_ns, raised_ms) in seen.alert_starts.iter().filter(|(_, t)| *t > live_ms + 500.0) {
        let Some(&shown_ms) = rows.get(&start_ns) else {
            // Raised in the last moments of the watch: not yet due.
            assert!(
                raised_ms > live_ms + 25_000.0 - 600.0,
                "alert {start_ns} never shown: {r}"
            );
            continue;
        };
        let latency = shown_ms - raised_ms;
        eprintln!("alert {start_ns}: on the page {latency:.0} ms after the service raised it");
        assert!(
            latency <= 500.0,
            "alert {start_ns} shown {latency:.0} ms after it was raised"
        );
        checked += 1;
    }
    assert!(checked >= 1, "no alert raised while the page watched: {r}");

    // The figure bends at the hip during the lifts.
    let (lo, hi) = (r["hip_min"].as_f64().unwrap(), r["hip_max"].as_f64().unwrap());
    assert!(hi - lo > 20.0, "hip angle stayed within {lo:.0}..{hi:.0} deg");
    assert!(r["updates_per_s"].as_f64().unwrap() >= 20.0, "{r}");
    assert_eq!(r["overview_live"], 1);
    for shot in ["subject.png", "overview.png"] {
        let len = std::fs::metadata(out.join(shot)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 10_000, "{shot}: {len} bytes");
    }
}

#[test]
fn fifty_subjects_keep_the_page_at_twenty_updates_a_second() {
    if let Some(why) = missing_browser() {
        eprintln!("SKIPPED: the headless-browser test needs {why}");
        return;
    }
    const N: u32 = 50;
    let prefix = Prefix::new("dash_e2e50");
    let ids: Vec<u32> = (1..=N).collect();
    let run_args: Vec<String> = ids
        .iter()
        .flat_map(|s| ["--subject-id".into(), s.to_string()])
        .collect();
    let run_args: Vec<&str> = run_args.iter().map(String::as_str).collect();
    let mut s = Scenario::run(&prefix, &run_args);
    let (dashboard, _dash_log, url) = start_dashboard(&prefix, &ids);
    simulate(&mut s, N);
    let out = out_dir("dashboard-e2e50");
    let cpu0 = cpu_s(dashboard.0.id());
    let t0 = std::time::Instant::now();
    let r = run_browser(&url, N as usize, 15, &out);
    let cpu = (cpu_s(dashboard.0.id()) - cpu0) / t0.elapsed().as_secs_f64();
    eprintln!("browser: {r}");
    eprintln!(
        "dashboard CPU over the run, {N} subjects: {:.1} % of a core",
        cpu * 100.0
    );
    assert_eq!(r["console_errors"].as_array().unwrap().len(), 0, "{r}");
    let rate = r["updates_per_s"].as_f64().unwrap();
    assert!(rate >= 20.0, "the subject page took {rate:.1} updates/s");
    assert_eq!(r["overview_live"], N, "{r}");
    assert!(r["overview_updates_per_s"].as_f64().unwrap() >= 3.0, "{r}");
}
