//! `ergostream run`: the service until SIGINT or SIGTERM.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::Result;
use clap::{Args, ValueEnum};

use super::{BodyArgs, IpcArgs};
use ergostream::pipeline::heading::HeadingMode;
use ergostream::pipeline::recording_run::Reason;
use ergostream::pipeline::Root;
use ergostream::service::config::LayoutValue;
use ergostream::service::{supervise, ServiceConfig, SubjectReport};

/// `--root`: where the Newton–Euler pass starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RootArg {
    /// Frame 0 from the right-foot sensor: every joint's loads (bottom-up).
    RightFoot,
    /// The pelvis from the waist sensor: the loads from L5/S1 up (top-down).
    Pelvis,
}

impl RootArg {
    pub fn root(self) -> Root {
        match self {
            RootArg::RightFoot => Root::RightFoot,
            RootArg::Pelvis => Root::Pelvis,
        }
    }
}

/// `--headings`: how the sensors' headings are taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum HeadingsArg {
    /// As reported: one world frame for every sensor.
    Shared,
    /// Each sensor's heading relative to the pelvis sensor's estimated from the motion
    /// and removed.
    Motion,
}

impl HeadingsArg {
    pub fn mode(self) -> HeadingMode {
        match self {
            HeadingsArg::Shared => HeadingMode::Shared,
            HeadingsArg::Motion => HeadingMode::Motion,
        }
    }
}

#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// Service configuration (TOML; see deploy/ergostream.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Subject id to serve; repeat for several (overrides the configuration's list).
    #[arg(long = "subject-id", value_name = "ID")]
    pub subjects: Vec<u32>,
    /// Filter: paper, butterworth-fast or sg-gyro (overrides the configuration).
    #[arg(long)]
    pub filter: Option<String>,
    /// Where the Newton–Euler pass starts (overrides the configuration's `root`).
    #[arg(long, value_enum)]
    pub root: Option<RootArg>,
    /// How the sensors' headings are taken (overrides the configuration's
    /// `headings`).
    #[arg(long, value_enum)]
    pub headings: Option<HeadingsArg>,
    /// Every subject's sensor layout (overrides the configuration): detect, full,
    /// lower-body, upper-body, trunk, or sensor names separated by commas.
    #[arg(long)]
    pub layout: Option<String>,
    /// Serve the subjects from this gateway's streams (many subjects per sample; see
    /// proto/README.md) instead of each subject's own topics.
    #[arg(long, value_name = "NAME")]
    pub gateway: Option<String>,
    /// Worker threads serving a gateway's subjects (default: one per core).
    #[arg(long, value_name = "N")]
    pub workers: Option<usize>,
    /// Serve subjects another running service already serves (their loads and alerts
    /// then come out twice); without it such a start is refused.
    #[arg(long)]
    pub allow_second_service: bool,
    #[command(flatten)]
    pub ipc: IpcArgs,
    #[command(flatten)]
    pub body: BodyArgs,
}

/// The configuration file, then the command line over it.
fn resolve(args: &RunArgs) -> Result<ServiceConfig> {
    let mut config = match &args.config {
        Some(path) => ServiceConfig::load(path)?,
        None => ServiceConfig::default(),
    };
    if !args.subjects.is_empty() {
        config.subjects = args.subjects.clone();
    }
    if let Some(f) = &args.filter {
        config.filter = f.clone();
    }
    if let Some(h) = args.headings {
        config.headings = h.mode().name().into();
    }
    if let Some(r) = args.root {
        config.root = r.root().name().into();
    }
    if args.gateway.is_some() {
        config.gateway = args.gateway.clone();
    }
    if args.workers.is_some() {
        config.workers = args.workers;
    }
    config.allow_second_service |= args.allow_second_service;
    if let Some(l) = &args.layout {
        config.layout = Some(LayoutValue::Name(l.clone()));
        config.subject.values_mut().for_each(|s| s.layout = None);
    }
    config.validate()?;
    Ok(config)
}

pub fn run(args: &RunArgs) -> Result<()> {
    let config = resolve(args)?;
    let model = args.body.build()?;
    let mut settings = args.ipc.settings()?;
    settings.handle_signals = false;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    eprintln!(
        "ergostream run: serving subjects {:?} with filter {}, root {}, headings {} (Ctrl-C to stop)",
        config.subjects, config.filter, config.root, config.headings
    );
    let stop = Arc::new(AtomicBool::new(false));
    let reports = runtime.block_on(supervise(
        settings,
        Arc::new(model),
        config,
        stop,
        termination(None),
    ))?;
    print_reports(&reports, &mut std::io::stderr())
}

/// Per-subject counts at exit: every frame that was not turned into outputs is in one
/// of them, by reason.
pub fn print_reports(reports: &[SubjectReport], out: &mut impl std::io::Write) -> Result<()> {
    for r in reports {
        let reasons: Vec<String> = Reason::ALL
            .iter()
            .zip(r.rejected_by)
            .filter(|(_, n)| *n > 0)
            .map(|(reason, n)| format!("{n} {}", reason.name()))
            .collect();
        let reasons = if reasons.is_empty() {
            String::new()
        } else {
            format!(" ({})", reasons.join(", "))
        };
        writeln!(
            out,
            "subject {}: {} frames received, {} skipped{reasons}, {} lost in {} sequence gaps, {} outputs, {} calibrations, {} alert events, {} lifts scored, {} hand loads refused",
            r.subject, r.received, r.rejected, r.lost, r.gaps, r.outputs, r.calibrations, r.alerts, r.lifts, r.hand_loads_refused
        )?;
        writeln!(
            out,
            "subject {}: sources: {} started, inherited calibration verified {}, replaced {}, outputs unverified {}; second publisher {}, its frames dropped {}",
            r.subject,
            r.sources,
            r.calibrations_verified,
            r.calibrations_replaced,
            r.unverified_outputs,
            r.second_publishers,
            r.second_publisher_frames
        )?;
    }
    Ok(())
}

/// Resolves on SIGINT, SIGTERM or after `duration`.
pub async fn termination(duration: Option<std::time::Duration>) {
    let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
        Ok(s) => s,
        Err(e) => {
            tracing::error!("cannot watch SIGTERM: {e}");
            return;
        }
    };
    let sleep = async {
        match duration {
            Some(d) => tokio::time::sleep(d).await,
            None => std::future::pending().await,
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => tracing::info!("SIGINT: stopping"),
        _ = term.recv() => tracing::info!("SIGTERM: stopping"),
        _ = sleep => {}
    }
}
