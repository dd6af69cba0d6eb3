//! Command-line interface: argument types and the commands they run.

mod evaluate;

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::model::spec::{BodySpec, SubjectSpec};
use crate::model::{inertia, urdf, Model, Sex};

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
        command: ModelCommand,
    },
    /// Batch inverse dynamics: joint states CSV in, joint loads CSV out.
    Dynamics(crate::batch::DynamicsArgs),
    /// Live demo: simulator (the four paper tasks), service and a console view of the
    /// L5/S1 loads and alerts.
    Demo(crate::demo::DemoArgs),
    /// Run a synthetic 10 kg lift through the Newton-Euler core (exact kinematics) and
    /// report the L5/S1 peaks next to the paper's table 7.
    Lift(crate::lift::LiftArgs),
    /// Simulate 16-IMU suits on workers and publish them over iceoryx2.
    Simulate(crate::simulate::SimulateArgs),
    /// Print a topic of one subject (imu, truth, joints, loads, alerts, ...) as it
    /// arrives.
    Subscribe(crate::subscribe::SubscribeArgs),
    /// The service: calibration, joint angles, filtering, Newton-Euler loads and L5/S1
    /// alerts for each subject, live over iceoryx2.
    Run(crate::service::RunArgs),
    /// Record one subject's streams into a session file (.ergo).
    Record(crate::session::record::RecordArgs),
    /// Publish a session file's frames on the live services with their recorded timing.
    Replay(crate::session::replay::ReplayArgs),
    /// The whole pipeline over a session file, in-process: CSV results and per-lift peaks.
    Analyze(crate::session::analyze::AnalyzeArgs),
    /// Write a session's sensor orientations as an OpenSim OpenSense .sto table.
    Export(crate::session::interchange::ExportArgs),
    /// Read an OpenSim OpenSense orientation .sto table into a session file.
    Import(crate::session::interchange::ImportArgs),
    /// What a session file holds: header, duration, gaps, dropouts, load changes.
    Inspect(crate::session::inspect::InspectArgs),
    /// Publish a control message (calibrate) or a hand load to the service.
    Send(crate::send::SendArgs),
    /// Simulator and pipeline against ground truth: angle, L5/S1 and alert errors.
    Evaluate(evaluate::EvaluateArgs),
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
    pub fn settings(&self) -> Result<crate::ipc::IpcSettings> {
        Ok(crate::ipc::IpcSettings::new(
            self.iceoryx2_config.as_deref(),
            self.prefix.as_deref(),
        )?)
    }
}

#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Frames, segments, masses and named joints.
    Show {
        #[command(flatten)]
        body: BodyArgs,
    },
    /// Write the model as URDF or as a model file.
    Export {
        #[command(flatten)]
        body: BodyArgs,
        #[arg(long, value_enum)]
        format: ExportFormat,
        /// Output file (default: standard output).
        #[arg(long, short)]
        output: Option<PathBuf>,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ExportFormat {
    Urdf,
    Toml,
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
            (_, Some(stature_m), Some(mass_kg), Some(sex)) => Some(SubjectSpec::Anthropometrics {
                stature_m,
                mass_kg,
                sex: match sex {
                    SexArg::M => Sex::Male,
                    SexArg::F => Sex::Female,
                },
            }),
            (Some(_), ..) => Some(SubjectSpec::Paper),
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

    /// The subject as a session header names it: `paper`, or `height=… mass=… sex=…`.
    pub fn profile(&self) -> String {
        self.spec()
            .map(|s| s.profile())
            .unwrap_or_else(|_| "paper".into())
    }

    /// Loads the model file and fits it to the requested subject.
    pub fn build(&self) -> Result<Model> {
        Ok(self.spec()?.build()?)
    }
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Model { command } => match command {
            ModelCommand::Show { body } => show(&body.build()?, &mut std::io::stdout().lock()),
            ModelCommand::Export { body, format, output } => {
                let model = body.build()?;
                let text = match format {
                    ExportFormat::Urdf => urdf::to_urdf(&model),
                    ExportFormat::Toml => model.file.to_toml(),
                };
                match output {
                    Some(path) => {
                        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
                    }
                    None => Ok(std::io::stdout().lock().write_all(text.as_bytes())?),
                }
            }
        },
        Command::Dynamics(args) => crate::batch::run_dynamics(&args),
        Command::Demo(args) => crate::demo::run_demo(&args),
        Command::Lift(args) => crate::lift::run_lift(&args),
        Command::Simulate(args) => crate::simulate::run(&args),
        Command::Subscribe(args) => crate::subscribe::run(&args),
        Command::Run(args) => crate::service::run(&args),
        Command::Evaluate(args) => {
            quiet_on_closed_pipe();
            evaluate::run(&args)
        }
        Command::Send(args) => crate::send::run(&args),
        Command::Record(args) => crate::session::record::run(&args),
        Command::Replay(args) => crate::session::replay::run(&args),
        Command::Inspect(args) => {
            quiet_on_closed_pipe();
            crate::session::inspect::run(&args)
        }
        Command::Export(args) => crate::session::interchange::export(&args),
        Command::Import(args) => crate::session::interchange::import(&args),
        Command::Analyze(args) => {
            quiet_on_closed_pipe();
            crate::session::analyze::run(&args)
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

fn show(model: &Model, out: &mut impl Write) -> Result<()> {
    writeln!(
        out,
        "model {} ({} frames, {} joint variables)",
        model.name,
        model.n_frames(),
        model.nv()
    )?;
    if let Some(s) = &model.file.subject {
        writeln!(
            out,
            "subject {}: {:.3} m, {:.2} kg, {}{}",
            s.name,
            s.stature_m,
            s.mass_kg,
            s.sex,
            s.age_years.map(|a| format!(", {a} years")).unwrap_or_default()
        )?;
    }
    writeln!(
        out,
        "\nframes (modified DH: Rx(alpha) Dx(a) Rz(theta_offset + q) Dz(d); m, rad)"
    )?;
    writeln!(
        out,
        "{:>3} {:>6}  {:<22} {:>9} {:>8} {:>9} {:>8}  variable (+ means)",
        "id", "parent", "name", "alpha", "a", "theta0", "d"
    )?;
    let lengths = model.file.length_map();
    for f in &model.file.frames {
        let ev = |s: &crate::model::Scalar| s.eval(&lengths).unwrap_or(f64::NAN);
        writeln!(
            out,
            "{:>3} {:>6}  {:<22} {:>9.4} {:>8.4} {:>9.4} {:>8.4}  {}",
            f.id,
            f.parent,
            f.name,
            ev(&f.alpha),
            ev(&f.a),
            ev(&f.theta_offset),
            ev(&f.d),
            f.q.as_ref().map_or("fixed".to_string(), |q| format!(
                "q: {} (+ {})",
                q.motion, q.positive
            ))
        )?;
    }
    writeln!(
        out,
        "\nsegments (centre of mass in the segment's frame, m; principal moments about it, kg m^2)"
    )?;
    writeln!(
        out,
        "{:<16} {:>5} {:>8}  {:>27}  {:>30}",
        "name", "frame", "mass kg", "com", "principal moments"
    )?;
    for s in &model.segments {
        let (moments, _) = inertia::principal(&s.inertia_com);
        writeln!(
            out,
            "{:<16} {:>5} {:>8.3}  ({:>7.4}, {:>7.4}, {:>7.4})  ({:.5}, {:.5}, {:.5})",
            s.name, s.frame, s.mass, s.com.x, s.com.y, s.com.z, moments.x, moments.y, moments.z
        )?;
    }
    let total = model.total_mass();
    write!(out, "total mass {total:.3} kg")?;
    if let Some(s) = &model.file.subject {
        let diff = total - s.mass_kg;
        if diff.abs() > 1e-9 {
            write!(out, " ({diff:+.3} kg against the subject's {:.2} kg", s.mass_kg)?;
            if s.name == "paper" {
                write!(out, ": the paper's table 3 applies its ratios to 80 kg")?;
            }
            write!(out, ")")?;
        } else {
            write!(out, " (= body mass)")?;
        }
    }
    writeln!(out)?;
    writeln!(
        out,
        "\njoints (outputs in N m; `valid` says when the loads are physically meaningful)"
    )?;
    for (ji, j) in model.joints.iter().enumerate() {
        writeln!(
            out,
            "{:<15} frames {:<14} valid: {}",
            j.name,
            format!("{:?}", j.frames),
            j.valid
        )?;
        for o in model.outputs.iter().filter(|o| o.joint == ji) {
            writeln!(
                out,
                "    {:<32} = {}n{}.{}   + = {}",
                o.name,
                if o.sign < 0.0 { "-" } else { " " },
                o.frame,
                ["x", "y", "z"][o.axis],
                o.positive
            )?;
        }
    }
    if !model.load_frames.is_empty() {
        writeln!(
            out,
            "\nhand load split equally over frames {:?}",
            model.load_frames
        )?;
    }
    Ok(())
}
