//! `ergostream demo`: the whole live chain on one machine. A simulator process (the
//! four paper tasks in a loop, paper subject, typical sensor noise) publishes IMU
//! frames and the true hand load; the service runs in this process; a console view
//! prints the L5/S1 moments, compression and alerts (each once, times from the session's
//! start) as a third consumer of the service's topics, and the dashboard, a process of
//! its own, shows them in the browser. Other processes can subscribe too (same
//! `--prefix`).

use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;
use ergostream_proto::{AlertEvent, LoadFrame, Topic};
use iceoryx2::prelude::CallbackProgression;

use super::run::{print_reports, termination};
use super::{BodyArgs, IpcArgs};
use ergostream::ingest::{run_stream, StreamEvent};
use ergostream::ipc::{IpcSettings, StreamSubscriber};
use ergostream::service::describe::{describe_alert_from, describe_loads_from};
use ergostream::service::{supervise, ServiceConfig};

#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Console lines per second of the L5/S1 view.
    #[arg(long, default_value_t = 4.0)]
    pub rate: f64,
    /// Filter of the service.
    #[arg(long, default_value = ergostream::pipeline::DEFAULT_FILTER)]
    pub filter: String,
    /// Address of the dashboard (the live view in the browser; loopback only here).
    #[arg(long, default_value = ergostream::dashboard::DEFAULT_LISTEN)]
    pub dashboard: std::net::SocketAddr,
    /// No dashboard.
    #[arg(long)]
    pub no_dashboard: bool,
    #[command(flatten)]
    pub ipc: IpcArgs,
    #[command(flatten)]
    pub body: BodyArgs,
}

const SUBJECT: u32 = 1;

/// A child process (the simulator, the dashboard), stopped when dropped.
struct Simulator(Child);

impl Drop for Simulator {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child's pid; no memory is touched.
        unsafe {
            libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM);
        }
        let _ = self.0.wait();
    }
}

fn start_simulator(args: &DemoArgs) -> Result<Simulator> {
    let exe = std::env::current_exe().context("locating the ergostream binary")?;
    let mut cmd = Command::new(exe);
    cmd.args(["simulate", "--task", "paper-tasks", "--noise", "typical"]);
    cmd.args(["--first-subject", &SUBJECT.to_string()]);
    if let Some(p) = &args.ipc.prefix {
        cmd.args(["--prefix", p]);
    }
    if let Some(c) = &args.ipc.iceoryx2_config {
        cmd.arg("--iceoryx2-config").arg(c);
    }
    Ok(Simulator(cmd.spawn().context("starting the simulator")?))
}

/// Starts `ergostream dashboard` for the demo's subject.
fn start_dashboard(args: &DemoArgs) -> Result<Simulator> {
    anyhow::ensure!(
        args.dashboard.ip().is_loopback(),
        "--dashboard {}: the demo's dashboard listens on loopback only (run `ergostream dashboard` with a token for more)",
        args.dashboard
    );
    let exe = std::env::current_exe().context("locating the ergostream binary")?;
    let mut cmd = Command::new(exe);
    cmd.args([
        "dashboard",
        "--subject-id",
        &SUBJECT.to_string(),
        "--allow-control",
    ]);
    cmd.arg("--listen").arg(args.dashboard.to_string());
    if let Some(p) = &args.ipc.prefix {
        cmd.args(["--prefix", p]);
    }
    if let Some(c) = &args.ipc.iceoryx2_config {
        cmd.arg("--iceoryx2-config").arg(c);
    }
    if let Some(m) = &args.body.model {
        cmd.arg("--model").arg(m);
    }
    Ok(Simulator(cmd.spawn().context("starting the dashboard")?))
}

/// Prints the loads and alerts of one subject until `stop`.
fn console(settings: &IpcSettings, stop: &AtomicBool, every_s: f64) -> Result<()> {
    let node = settings.node(&format!("ergostream-console-{}", std::process::id()))?;
    let loads = StreamSubscriber::<LoadFrame>::new(&node, Topic::Loads, SUBJECT)?;
    let alerts = StreamSubscriber::<AlertEvent>::new(&node, Topic::Alerts, SUBJECT)?;
    let every_ns = (every_s * 1e9) as u64;
    let mut next_ns = 0u64;
    let mut active: u32 = 0;
    // Times count from the first loads of the session.
    let mut origin_ns: Option<u64> = None;
    run_stream(&node, &loads, Some(stop), |event| -> Result<_> {
        if let StreamEvent::Frame(f) | StreamEvent::History(f) = event {
            origin_ns.get_or_insert(f.estimate_time_ns);
        }
        while let Ok(Some(a)) = alerts.receive() {
            if a.phase == 1 {
                active += 1;
            } else {
                active = active.saturating_sub(1);
            }
            println!(
                "  ** {}",
                describe_alert_from(&a, origin_ns.unwrap_or(a.start_ns))
            );
        }
        match event {
            StreamEvent::Frame(f) if f.estimate_time_ns >= next_ns => {
                next_ns = f.estimate_time_ns.saturating_add(every_ns);
                println!(
                    "{}{}",
                    describe_loads_from(f, origin_ns.unwrap_or(f.estimate_time_ns)),
                    if active > 0 { "  [ALERT]" } else { "" }
                );
            }
            StreamEvent::Lost => println!("  (no loads for 250 ms)"),
            _ => {}
        }
        Ok(CallbackProgression::Continue)
    })?;
    Ok(())
}

pub fn run(args: &DemoArgs) -> Result<()> {
    anyhow::ensure!(
        args.rate.is_finite() && args.rate >= 0.1,
        "--rate {}: must be at least 0.1 lines per second",
        args.rate
    );
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0 && d < 1e9,
            "--duration {d}: must be a positive number of seconds"
        );
    }
    let model = Arc::new(args.body.build()?);
    let mut settings = args.ipc.settings()?;
    settings.handle_signals = false;
    let config = ServiceConfig {
        subjects: vec![SUBJECT],
        filter: args.filter.clone(),
        ..ServiceConfig::default()
    };
    let stop = Arc::new(AtomicBool::new(false));
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    let duration = args.duration.map(Duration::from_secs_f64);
    println!("ergostream demo: simulator (four paper tasks, 10 kg), service and console; Ctrl-C stops");
    if args.no_dashboard {
    } else if args.dashboard.port() == 0 {
        println!("dashboard: on a free port, its address follows");
    } else {
        println!(
            "dashboard: http://{}/ (overview), http://{}/subject/{SUBJECT}",
            args.dashboard, args.dashboard
        );
    }
    let reports = runtime.block_on(async {
        let dashboard = if args.no_dashboard {
            None
        } else {
            Some(start_dashboard(args)?)
        };
        let simulator = start_simulator(args)?;
        let console_task = {
            let (settings, stop) = (settings.clone(), stop.clone());
            let every = 1.0 / args.rate;
            tokio::task::spawn_blocking(move || console(&settings, &stop, every))
        };
        let reports = supervise(settings, model, config, stop.clone(), termination(duration)).await;
        stop.store(true, Ordering::Relaxed);
        drop(simulator);
        drop(dashboard);
        console_task.await.context("console task")??;
        Ok::<_, anyhow::Error>(reports?)
    })?;
    print_reports(&reports, &mut std::io::stdout())
}
