//! `ergostream simulate`: suits on simulated workers, published over iceoryx2 or
//! written to a session file.

use std::sync::atomic::AtomicBool;

use anyhow::{bail, Result};
use clap::{Args, ValueEnum};

use super::{BodyArgs, IpcArgs};
use ergostream::model::layout::SensorLayout;
use ergostream::sim::publish::{publish, write_session, Pacing, SimConfig, Simulation};
use ergostream::sim::suit::{HeadingErrors, Noise};

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum NoiseArg {
    None,
    Typical,
}

#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// Movement: squat-symmetric-close, stoop-symmetric-far, squat-asymmetric-close,
    /// stoop-asymmetric-close, stand, random. Repeats until stopped.
    #[arg(long, default_value = "squat-symmetric-close")]
    pub task: String,
    /// Number of workers; subject ids run from --first-subject.
    #[arg(long, default_value_t = 1)]
    pub subjects: u32,
    #[arg(long, default_value_t = 1)]
    pub first_subject: u32,
    /// Stop after this many frames per subject (default: run until Ctrl-C).
    #[arg(long)]
    pub count: Option<u64>,
    /// Stop after this many seconds of simulated time.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Simulated seconds per wall-clock second.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// As fast as possible (no pacing).
    #[arg(long)]
    pub fast: bool,
    #[arg(long, value_enum, default_value = "typical")]
    pub noise: NoiseArg,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Still N-pose before each repetition of a task, s.
    #[arg(long, default_value_t = 2.0)]
    pub lead_in: f64,
    /// Frame rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub rate_hz: f64,
    /// Stamp frames with the moment they are sent instead of their deadline (for
    /// measuring the IPC latency alone).
    #[arg(long)]
    pub stamp_at_send: bool,
    /// Publish on this gateway's streams (many subjects per sample, one slice per topic
    /// and frame period; see proto/README.md) instead of each subject's own topics.
    #[arg(long, value_name = "NAME", conflicts_with = "out")]
    pub gateway: Option<String>,
    /// Write the session to this file (`.ergo`: IMU frames, truth, hand-load changes)
    /// instead of publishing it; needs --count or --duration, one subject.
    #[arg(long, value_name = "FILE")]
    pub out: Option<std::path::PathBuf>,
    /// With --out: keep the truth of every N-th frame only (smaller files).
    #[arg(long, default_value_t = 1, requires = "out")]
    pub truth_every: u64,
    /// With --out: replace an existing session file.
    #[arg(long, requires = "out")]
    pub force: bool,
    /// The sensors the suits wear: full, lower-body, upper-body, trunk, or sensor names
    /// separated by commas (waist,t3,head); the others are left out of the frames.
    #[arg(long, default_value = "full", value_parser = parse_layout)]
    pub layout: SensorLayout,
    #[command(flatten)]
    pub headings: HeadingArgs,
    #[command(flatten)]
    pub ipc: IpcArgs,
    #[command(flatten)]
    pub body: BodyArgs,
}

/// Per-sensor heading errors of the simulated suit.
#[derive(Debug, Clone, Copy, Args)]
pub struct HeadingArgs {
    /// Give every sensor its own constant heading offset, uniform in ±this, deg (each
    /// sensor's fusion keeps its own heading).
    #[arg(long, default_value_t = 0.0, value_name = "DEG")]
    pub heading_offset_deg: f64,
    /// Largest per-sensor heading drift, deg/min (default: the noise model's, 1 for
    /// typical, 0 for none).
    #[arg(long, value_name = "DEG_PER_MIN")]
    pub heading_drift_deg_per_min: Option<f64>,
}

impl HeadingArgs {
    pub fn errors(self) -> HeadingErrors {
        HeadingErrors {
            offset_deg: self.heading_offset_deg,
            drift_deg_per_min: self.heading_drift_deg_per_min,
        }
    }
}

impl SimulateArgs {
    /// The library's description of what to simulate.
    pub fn sim_config(&self) -> Result<SimConfig> {
        Ok(SimConfig {
            task: self.task.clone(),
            subjects: self.subjects,
            first_subject: self.first_subject,
            noise: self.noise.noise(),
            headings: self.headings.errors(),
            seed: self.seed,
            lead_in_s: self.lead_in,
            rate_hz: self.rate_hz,
            body: self.body.spec()?,
            layout: self.layout,
        })
    }
}

/// `--layout`: a named layout or a list of sensors ([`SensorLayout::parse`]).
pub fn parse_layout(text: &str) -> Result<SensorLayout, String> {
    SensorLayout::parse(text).map_err(|e| e.to_string())
}

impl NoiseArg {
    pub fn noise(self) -> Noise {
        match self {
            NoiseArg::None => Noise::None,
            NoiseArg::Typical => Noise::Typical,
        }
    }
}

pub fn run(args: &SimulateArgs) -> Result<()> {
    let config = args.sim_config()?;
    config.validate()?;
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration {d}: must be a positive number of seconds");
        }
    }
    let frames = match (args.count, args.duration) {
        (Some(c), Some(d)) => c.min((d * args.rate_hz).round() as u64),
        (Some(c), None) => c,
        (None, Some(d)) => (d * args.rate_hz).round() as u64,
        (None, None) if args.out.is_some() => bail!("--out needs --count or --duration"),
        (None, None) => u64::MAX,
    };
    if let Some(path) = &args.out {
        if args.subjects != 1 {
            bail!("--out writes one subject's session; drop --subjects");
        }
        let w = write_session(&config, path, frames, args.truth_every, args.force)?;
        eprintln!(
            "{}: {} frames, {} records, {} bytes",
            path.display(),
            w.frames,
            w.records,
            w.bytes
        );
        return Ok(());
    }
    let mut session = Simulation::new(&config)?;
    let settings = args.ipc.settings()?;
    let node = settings.node(&format!("ergostream-simulate-{}", std::process::id()))?;
    let movement = &session.movement;
    tracing::info!(task = movement.name, subjects = args.subjects, "simulating");
    eprintln!(
        "simulating {} ({:.1} s per repetition) for subjects {}..={} at {} Hz{}",
        movement.name,
        movement.duration_s(),
        args.first_subject,
        args.first_subject + args.subjects - 1,
        args.rate_hz,
        if args.fast {
            ", as fast as possible".to_string()
        } else {
            format!(", {}x real time", args.speed)
        }
    );
    let pacing = Pacing {
        speed: args.speed,
        fast: args.fast,
        stamp_at_send: args.stamp_at_send,
        frames,
    };
    super::check_gateway(args.gateway.as_deref())?;
    let p = publish(
        &node,
        &mut session,
        pacing,
        args.gateway.as_deref(),
        &AtomicBool::new(false),
    )?;
    let per = p.work_per_subject_frame_s;
    eprintln!(
        "published {} frames per subject for {} subjects in {:.2} s ({} frames more than a period late); {:.2} us of work per subject-frame, {:.2} of them sending ({:.0} subjects per core at {} Hz)",
        p.frames,
        args.subjects,
        p.wall_s,
        p.late,
        per * 1e6,
        p.send_per_subject_frame_s * 1e6,
        1.0 / (per * args.rate_hz),
        args.rate_hz
    );
    Ok(())
}
