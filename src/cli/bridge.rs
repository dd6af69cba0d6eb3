//! `ergostream bridge`: vendor live streams onto the services.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};

use super::IpcArgs;
use ergostream::bridge::mvn::{self, DataChoice, MvnConfig, Subjects};
use ergostream::bridge::zenoh::{self, ZenohBridgeConfig};

#[derive(Debug, Subcommand)]
pub enum BridgeCommand {
    /// The Xsens MVN real-time network stream (UDP): per-sensor (type 23) or segment
    /// (type 02) orientations published as IMU frames; counters as one JSON line on
    /// stdout at exit (SIGINT/SIGTERM).
    Mvn(MvnArgs),
    /// Our topics between hosts over Zenoh (`ergostream/<site>/<subject>/<topic>`): the
    /// configured topics exported from this host's services and imported into them (see
    /// deploy/README.md); counters as one JSON line on stdout at exit (SIGINT/SIGTERM).
    Zenoh(ZenohArgs),
}

#[derive(Debug, Clone, Args)]
pub struct ZenohArgs {
    /// The bridge's configuration (TOML: site, endpoints, topics, local services,
    /// authentication, the peers allowed to publish each subject; see deploy/zenoh/).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    #[command(flatten)]
    pub ipc: IpcArgs,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum DataArg {
    /// Tracker data while a character sends it, else segment orientations.
    Auto,
    Trackers,
    Segments,
}

#[derive(Debug, Clone, Args)]
pub struct MvnArgs {
    /// UDP address to listen on (the stream is unauthenticated: a LAN address accepts
    /// frames from anyone on that network).
    #[arg(long, default_value = mvn::DEFAULT_LISTEN)]
    pub listen: SocketAddr,
    /// `N`: character c publishes as subject N + c; or `C=N` (repeatable): character C
    /// as subject N, other characters dropped. Default 1.
    #[arg(long = "subject", value_name = "N | C=N")]
    pub subjects: Vec<String>,
    /// Which MVN data becomes the sensors.
    #[arg(long, value_enum, default_value = "auto")]
    pub data: DataArg,
    #[command(flatten)]
    pub ipc: IpcArgs,
}

/// `--subject` values as a mapping.
pub fn parse_subjects(values: &[String]) -> Result<Subjects> {
    let pairs = values.iter().filter(|v| v.contains('=')).count();
    if values.is_empty() {
        return Ok(Subjects::Offset(1));
    }
    if pairs == 0 {
        if values.len() > 1 {
            bail!(
                "--subject N given {} times: give it once, or as C=N pairs",
                values.len()
            );
        }
        let n: u32 = values[0]
            .trim()
            .parse()
            .with_context(|| format!("--subject {}: not a subject id", values[0]))?;
        if n.checked_add(255).is_none() {
            bail!(
                "--subject {n}: characters 0-255 would need subject ids past {}",
                u32::MAX
            );
        }
        return Ok(Subjects::Offset(n));
    }
    if pairs != values.len() {
        bail!("--subject: give either one N or only C=N pairs");
    }
    let mut map: Vec<(u8, u32)> = Vec::new();
    for v in values {
        let (c, n) = v.split_once('=').unwrap_or((v, ""));
        let c: u8 = c
            .trim()
            .parse()
            .with_context(|| format!("--subject {v}: `{c}` is not a character id (0-255)"))?;
        let n: u32 = n
            .trim()
            .parse()
            .with_context(|| format!("--subject {v}: `{n}` is not a subject id"))?;
        if let Some((_, s)) = map.iter().find(|(k, _)| *k == c) {
            bail!("--subject {v}: character {c} is already subject {s}");
        }
        if let Some((k, _)) = map.iter().find(|(_, s)| *s == n) {
            bail!("--subject {v}: subject {n} is already character {k}");
        }
        map.push((c, n));
    }
    Ok(Subjects::Map(map))
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// SIGINT and SIGTERM set [`STOP`]; without SA_RESTART, so a waiting receive returns.
fn catch_termination() -> Result<()> {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction with a handler that only stores to an atomic.
        let r = unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(sig, &action, std::ptr::null_mut())
        };
        if r != 0 {
            bail!(
                "installing the signal handler: {}",
                std::io::Error::last_os_error()
            );
        }
    }
    Ok(())
}

pub fn run(command: &BridgeCommand) -> Result<()> {
    match command {
        BridgeCommand::Mvn(args) => run_mvn(args),
        BridgeCommand::Zenoh(args) => run_zenoh(args),
    }
}

fn run_mvn(args: &MvnArgs) -> Result<()> {
    let config = MvnConfig {
        listen: args.listen,
        subjects: parse_subjects(&args.subjects)?,
        data: match args.data {
            DataArg::Auto => DataChoice::Auto,
            DataArg::Trackers => DataChoice::Trackers,
            DataArg::Segments => DataChoice::Segments,
        },
    };
    let mut settings = args.ipc.settings()?;
    settings.handle_signals = false;
    catch_termination()?;
    let summary = mvn::run(&config, &settings, &STOP, |addr| {
        eprintln!("ergostream bridge mvn: listening on udp {addr} (Ctrl-C to stop)");
    })?;
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}

fn run_zenoh(args: &ZenohArgs) -> Result<()> {
    let config = ZenohBridgeConfig::load(&args.config)?;
    let mut settings = args.ipc.settings()?;
    settings.handle_signals = false;
    catch_termination()?;
    let names = |t: &[ergostream_proto::Topic]| t.iter().map(|t| t.name()).collect::<Vec<_>>().join(", ");
    let summary = zenoh::run(&config, &settings, &STOP, |zid| {
        eprintln!(
            "ergostream bridge zenoh: site {}, Zenoh id {zid}, exporting [{}], importing [{}], {} (Ctrl-C to stop)",
            config.site,
            names(&config.export),
            names(&config.import),
            config.exposure(),
        );
    })?;
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Result<Subjects> {
        parse_subjects(&v.iter().map(|x| x.to_string()).collect::<Vec<_>>())
    }

    #[test]
    fn subject_options() {
        assert_eq!(s(&[]).unwrap(), Subjects::Offset(1));
        assert_eq!(s(&["7"]).unwrap(), Subjects::Offset(7));
        assert_eq!(s(&["0=3", "2=9"]).unwrap(), Subjects::Map(vec![(0, 3), (2, 9)]));
        for bad in [
            &["1", "2"][..],
            &["1", "0=2"],
            &["256=1"],
            &["0=1", "0=2"],
            &["0=1", "1=1"],
            &["x"],
            &["4294967295"],
        ] {
            assert!(s(bad).is_err(), "{bad:?}");
        }
    }
}
