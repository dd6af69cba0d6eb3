//! `ergostream dashboard`: the live view in the browser, a process of its own.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use clap::Args;

use super::{BodyArgs, IpcArgs};
use ergostream::dashboard::{
    check_token, serve, ConnectionLimits, DashboardConfig, Subjects, DEFAULT_LISTEN, DEFAULT_MAX_CONNECTIONS,
};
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
    /// with `?token=`): 16 characters at least, of A-Z a-z 0-9 . _ ~ + / = -. Other
    /// users of the host see command lines: prefer --token-file.
    #[arg(long, conflicts_with = "token_file")]
    pub token: Option<String>,
    /// File holding the token (first line); readable by its owner only.
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
    /// Connections held at most (each an open file); a quarter are kept for clients
    /// that passed the token check. Beyond, the oldest connection that sent no such
    /// request is closed, or the new one refused.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_MAX_CONNECTIONS)]
    pub max_connections: usize,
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
        (Some(t), _) => {
            check_token(t).context("--token")?;
            Some(t.clone())
        }
        (None, Some(f)) => Some(token_from(f)?),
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
    config.connections = ConnectionLimits::new(args.max_connections);
    config.validate()?;
    Ok(config)
}

/// The token on the first line of `file`; warns if other users may read the file.
fn token_from(file: &Path) -> Result<String> {
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("reading the token file {}", file.display()))?;
    let token = text.lines().next().unwrap_or("").trim();
    if token.is_empty() {
        if text.trim().is_empty() {
            bail!(
                "the token file {} is empty: write the token on its first line",
                file.display()
            );
        }
        bail!(
            "the token file {} has an empty first line: the token must be on it",
            file.display()
        );
    }
    check_token(token).with_context(|| format!("the token file {}", file.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        if let Ok(meta) = std::fs::metadata(file) {
            let mode = meta.permissions().mode() & 0o777;
            if mode & 0o044 != 0 {
                eprintln!(
                    "warning: the token file {} can be read by other users (mode {mode:03o}): \
                     chmod 600 it",
                    file.display()
                );
            }
        }
    }
    Ok(token.to_string())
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
