//! `ergostream dashboard`: the live view in the browser, a process of its own.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Args;

use super::{BodyArgs, IpcArgs};
use ergostream::dashboard::{serve, DashboardConfig, Subjects, DEFAULT_LISTEN};
use ergostream::service::ServiceConfig;

#[derive(Debug, Clone, Args)]
pub struct DashboardArgs {
    /// Address to listen on; a non-loopback one requires --token or --token-file.
    #[arg(long, default_value = DEFAULT_LISTEN)]
    pub listen: SocketAddr,
    /// The service's configuration file: its subjects, gateway and alert levels.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Subject id to show; repeat for several (overrides the configuration's list).
    #[arg(long = "subject-id", value_name = "ID")]
    pub subjects: Vec<u32>,
    /// Read the outputs of this gateway (overrides the configuration); with no
    /// subjects named, every subject that appears is shown.
    #[arg(long, value_name = "NAME")]
    pub gateway: Option<String>,
    /// Token every request must carry (`Authorization: Bearer`, or open the page once
    /// with `?token=`). Other users of the host see command lines: prefer --token-file.
    #[arg(long, conflicts_with = "token_file")]
    pub token: Option<String>,
    /// File holding the token (first line).
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
    /// Let the pages ask the service to calibrate again and set the hand load.
    #[arg(long)]
    pub allow_control: bool,
    /// Updates per second of a subject's page.
    #[arg(long, default_value_t = 25.0)]
    pub subject_rate: f64,
    /// Updates per second of the overview.
    #[arg(long, default_value_t = 5.0)]
    pub overview_rate: f64,
    #[command(flatten)]
    pub ipc: IpcArgs,
    #[command(flatten)]
    pub body: BodyArgs,
}

/// The dashboard's configuration from its arguments.
pub fn config(args: &DashboardArgs) -> Result<DashboardConfig> {
    let service = match &args.config {
        Some(path) => ServiceConfig::load(path)?,
        None => ServiceConfig::default(),
    };
    let gateway = args.gateway.clone().or(service.gateway.clone());
    super::check_gateway(gateway.as_deref())?;
    let ids = if !args.subjects.is_empty() {
        args.subjects.clone()
    } else if args.config.is_some() || gateway.is_none() {
        service.subjects.clone()
    } else {
        Vec::new()
    };
    let token = match (&args.token, &args.token_file) {
        (Some(t), _) => Some(t.clone()),
        (None, Some(f)) => {
            let text = std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
            Some(text.lines().next().unwrap_or("").trim().to_string())
        }
        (None, None) => None,
    };
    let mut config = DashboardConfig::new(
        args.listen,
        Subjects {
            every_seen: gateway.is_some() && ids.is_empty(),
            listed: ids.iter().map(|&id| (id, service.limits_for(id))).collect(),
            gateway,
            default_limits: service.limits,
        },
    );
    config.token = token;
    config.allow_control = args.allow_control;
    config.subject_hz = args.subject_rate;
    config.overview_hz = args.overview_rate;
    config.validate()?;
    Ok(config)
}

pub fn run(args: &DashboardArgs) -> Result<()> {
    let config = config(args)?;
    let model = Arc::new(args.body.build()?);
    let mut settings = args.ipc.settings()?;
    settings.handle_signals = false;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    let with_token = config.token.is_some();
    let control = config.allow_control;
    runtime.block_on(serve(
        config,
        model,
        settings,
        async {
            super::run::termination(None).await;
        },
        move |addr| {
            eprintln!(
                "ergostream dashboard: http://{addr}/{}{}",
                if with_token { "?token=<token>" } else { "" },
                if control {
                    " (control allowed)"
                } else {
                    " (read-only)"
                }
            );
        },
    ))?;
    Ok(())
}
