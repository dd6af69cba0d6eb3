//! Command-line interface: argument types and the commands they run.

mod analyze;
mod bench;
mod bridge;
mod dashboard;
mod demo;
mod dynamics;
mod evaluate;
mod inspect;
mod interchange;
mod lift;
mod model;
mod record;
mod replay;
mod run;
mod send;
pub mod simulate;
mod subscribe;

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};

use ergostream::model::spec::{AnthropometrySpec, BodySpec};
use ergostream::model::{Model, Sex};

#[derive(Debug, Parser)]
#[command(
    name = "ergostream",
    version,
    about = "Live IMU streaming and whole-body joint loads for ergonomics"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect or export the body model.
    Model {
        #[command(subcommand)]
        command: model::ModelCommand,
    },
    /// Batch inverse dynamics: joint states CSV in, joint loads CSV out.
    Dynamics(dynamics::DynamicsArgs),
    /// The live view in the browser: an overview of every subject and a page per
    /// subject, read from the service's topics.
    Dashboard(dashboard::DashboardArgs),
    /// Live demo: simulator (the four paper tasks), service and a console view of the
    /// L5/S1 loads and alerts.
    Demo(demo::DemoArgs),
    /// Run a synthetic 10 kg lift through the Newton-Euler core (exact kinematics) and
    /// report the L5/S1 peaks next to the paper's table 7.
    Lift(lift::LiftArgs),
    /// Simulate 16-IMU suits on workers and publish them over iceoryx2.
    Simulate(simulate::SimulateArgs),
    /// Print a topic of one subject (imu, truth, joints, loads, alerts, ...) as it
    /// arrives.
    Subscribe(subscribe::SubscribeArgs),
    /// The service: calibration, joint angles, filtering, Newton-Euler loads and L5/S1
    /// alerts for each subject, live over iceoryx2.
    Run(run::RunArgs),
    /// Record one subject's streams into a session file (.ergo).
    Record(record::RecordArgs),
    /// Publish a session file's (or any recording's) frames on the live services with
    /// their recorded timing; `--fan-out N`: as N subjects at once (a load generator).
    Replay(replay::ReplayArgs),
    /// The whole pipeline over a session file (or any recording `import` reads),
    /// in-process: CSV results and per-lift peaks.
    Analyze(analyze::AnalyzeArgs),
    /// Write a session's sensor orientations as an OpenSim OpenSense .sto table.
    Export(interchange::ExportArgs),
    /// Read a recording into a session file: an orientation table (OpenSense .sto,
    /// CSV), an Xsens MVNX export, or a per-sensor recording (Xsens MT Manager, Movella
    /// DOT).
    Import(interchange::ImportArgs),
    /// What a session file holds: header, duration, gaps, dropouts, load changes.
    Inspect(inspect::InspectArgs),
    /// Publish a control message (calibrate) or a hand load to the service.
    Send(send::SendArgs),
    /// Simulator and pipeline against ground truth: angle, L5/S1 and alert errors.
    Evaluate(evaluate::EvaluateArgs),
    /// Measure the service under load on this host.
    Bench {
        #[command(subcommand)]
        command: bench::BenchCommand,
    },
    /// Vendor live streams published as IMU frames (Xsens MVN over UDP), and our topics
    /// between hosts (Zenoh).
    Bridge {
        #[command(subcommand)]
        command: bridge::BridgeCommand,
    },
}

impl Cli {
    /// Log directives that keep a command's console from saying a thing twice (the
    /// demo's console prints each alert itself).
    pub fn quiet_log_targets(&self) -> Vec<String> {
        match self.command {
            Command::Demo(_) => vec![format!("{}=off", ergostream::service::describe::ALERT_LOG_TARGET)],
            _ => Vec::new(),
        }
    }
}

/// Where processes meet over iceoryx2.
#[derive(Debug, Clone, Args)]
pub struct IpcArgs {
    /// Shared-memory name prefix (default: $ERGOSTREAM_IPC_PREFIX, else `ergostream_`);
    /// processes only see each other with the same prefix.
    #[arg(long)]
    pub prefix: Option<String>,
    /// iceoryx2 configuration file (see deploy/iceoryx2.toml).
    #[arg(long, value_name = "FILE")]
    pub iceoryx2_config: Option<PathBuf>,
}

impl IpcArgs {
    pub fn settings(&self) -> Result<ergostream::ipc::IpcSettings> {
        Ok(ergostream::ipc::IpcSettings::new(
            self.iceoryx2_config.as_deref(),
            self.prefix.as_deref(),
        )?)
    }
}

/// Which body: a model file or preset, and the subject to fit it to.
#[derive(Debug, Clone, Args)]
pub struct BodyArgs {
    /// Model file (TOML); default: the built-in paper model.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Built-in model preset.
    #[arg(long, default_value = "paper", conflicts_with = "model")]
    pub preset: String,
    /// `paper`: the paper's example subject (tables 2-4) as in the model file.
    #[arg(long, conflicts_with_all = ["height", "mass", "sex"])]
    pub subject: Option<String>,
    /// Stature, m (with --mass and --sex).
    #[arg(long, requires_all = ["mass", "sex"])]
    pub height: Option<f64>,
    /// Body mass, kg.
    #[arg(long, requires_all = ["height", "sex"])]
    pub mass: Option<f64>,
    #[arg(long, value_enum, requires_all = ["height", "mass"])]
    pub sex: Option<SexArg>,
    /// A measured segment length replacing the scaled one, e.g. `--length l27=0.31` (m).
    #[arg(long = "length", value_name = "NAME=M")]
    pub lengths: Vec<String>,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum SexArg {
    #[value(alias = "male")]
    M,
    #[value(alias = "female")]
    F,
}

impl BodyArgs {
    /// The library's description of the body these arguments name.
    pub fn spec(&self) -> Result<BodySpec> {
        let subject = match (&self.subject, self.height, self.mass, self.sex) {
            (Some(s), ..) if s != "paper" => {
                bail!("unknown subject `{s}` (known: paper; or give --height, --mass and --sex)")
            }
            (_, Some(stature_m), Some(mass_kg), Some(sex)) => Some(AnthropometrySpec::Anthropometrics {
                stature_m,
                mass_kg,
                sex: match sex {
                    SexArg::M => Sex::Male,
                    SexArg::F => Sex::Female,
                },
            }),
            (Some(_), ..) => Some(AnthropometrySpec::Paper),
            _ => None,
        };
        let mut lengths = Vec::new();
        for spec in &self.lengths {
            let (name, value) = spec
                .split_once('=')
                .with_context(|| format!("--length {spec}: expected NAME=METRES, e.g. l27=0.31"))?;
            let metres: f64 = value
                .trim()
                .parse()
                .with_context(|| format!("--length {spec}: `{value}` is not a number"))?;
            lengths.push((name.trim().to_string(), metres));
        }
        Ok(BodySpec {
            model: self.model.clone(),
            preset: self.preset.clone(),
            subject,
            lengths,
        })
    }

    /// Loads the model file and fits it to the requested subject.
    pub fn build(&self) -> Result<Model> {
        Ok(self.spec()?.build()?)
    }
}

/// Refuses a `--gateway` value that is not a gateway name.
pub fn check_gateway(gateway: Option<&str>) -> Result<()> {
    if let Some(g) = gateway {
        anyhow::ensure!(
            ergostream_proto::is_gateway_name(g),
            "--gateway `{g}`: not a gateway name (1 to {} letters, digits, `-` or `_`)",
            ergostream_proto::MAX_GATEWAY_NAME
        );
    }
    Ok(())
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Model { command } => model::run(command),
        Command::Dynamics(args) => dynamics::run(&args),
        Command::Dashboard(args) => dashboard::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Lift(args) => lift::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Subscribe(args) => subscribe::run(&args),
        Command::Run(args) => run::run(&args),
        Command::Evaluate(args) => {
            quiet_on_closed_pipe();
            evaluate::run(&args)
        }
        Command::Send(args) => send::run(&args),
        Command::Bench { command } => bench::run_command(&command),
        Command::Bridge { command } => bridge::run(&command),
        Command::Record(args) => record::run(&args),
        Command::Replay(args) => replay::run(&args),
        Command::Inspect(args) => {
            quiet_on_closed_pipe();
            inspect::run(&args)
        }
        Command::Export(args) => interchange::run_export(&args),
        Command::Import(args) => interchange::run_import(&args),
        Command::Analyze(args) => {
            quiet_on_closed_pipe();
            analyze::run(&args)
        }
    }
}

/// Report commands end quietly when their reader goes away (`| head`), as Unix tools
/// do. Not for the IPC commands: iceoryx2's sockets must not raise SIGPIPE there.
fn quiet_on_closed_pipe() {
    // SAFETY: restores the default disposition of one signal before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(test)]
mod tests {
    /// clap's own consistency checks over every command (duplicate options and the like).
    #[test]
    fn command_line_definition_is_consistent() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
