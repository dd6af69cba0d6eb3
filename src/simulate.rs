//! `ergostream simulate`: suits on simulated workers, published over iceoryx2 at
//! 100 Hz on absolute deadlines, with ground truth on the truth topic.

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use ergostream_proto::{HandLoad, ImuFrame, Topic, TruthFrame, N_JOINT_VARIABLES, N_NAMED_OUTPUTS};
use iceoryx2::node::NodeWaitFailure;
use rand::{Rng, SeedableRng};

use crate::cli::{BodyArgs, IpcArgs};
use crate::clock::monotonic_ns;
use crate::dynamics::{forward_kinematics, rnea, Data, Pose, RneaError, State};
use crate::ipc::StreamPublisher;
use crate::model::spec::{BodyError, BodySpec};
use crate::model::Model;
use crate::sim::suit::{Noise, Suit};
use crate::sim::tasks;
use crate::sim::Movement;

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
    /// Write the session to this file (`.ergo`: IMU frames, truth, hand-load changes)
    /// instead of publishing it; needs --count or --duration, one subject.
    #[arg(long, value_name = "FILE")]
    pub out: Option<std::path::PathBuf>,
    /// With --out: keep the truth of every N-th frame only (smaller files).
    #[arg(long, default_value_t = 1, requires = "out")]
    pub truth_every: u64,
    #[command(flatten)]
    pub ipc: IpcArgs,
    #[command(flatten)]
    pub body: BodyArgs,
}

impl SimulateArgs {
    /// The library's description of what to simulate.
    pub fn sim_config(&self) -> Result<SimConfig> {
        Ok(SimConfig {
            task: self.task.clone(),
            subjects: self.subjects,
            first_subject: self.first_subject,
            noise: match self.noise {
                NoiseArg::None => Noise::None,
                NoiseArg::Typical => Noise::Typical,
            },
            seed: self.seed,
            lead_in_s: self.lead_in,
            rate_hz: self.rate_hz,
            body: self.body.spec()?,
        })
    }
}

/// What to simulate: the movement, the workers and their suits.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Movement (see [`tasks::ALL_TASKS`]); repeats.
    pub task: String,
    /// Number of workers; subject ids run from `first_subject`.
    pub subjects: u32,
    pub first_subject: u32,
    pub noise: Noise,
    pub seed: u64,
    /// Still N-pose before each repetition of a task, s.
    pub lead_in_s: f64,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    pub body: BodySpec,
}

impl SimConfig {
    /// One subject, 100 Hz, 2 s lead-in: the session `evaluate` and tests step through
    /// in-process.
    pub fn offline(task: &str, noise: Noise, seed: u64, body: BodySpec) -> Self {
        SimConfig {
            task: task.into(),
            subjects: 1,
            first_subject: 1,
            noise,
            seed,
            lead_in_s: 2.0,
            rate_hz: 100.0,
            body,
        }
    }
}

/// Why a simulation could not be set up or stepped.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("rate ({rate_hz} Hz) and subjects ({subjects}) must be positive")]
    NotPositive { rate_hz: f64, subjects: u32 },
    #[error(transparent)]
    Body(#[from] BodyError),
    #[error("simulate needs the paper's whole-body model (38 variables, 42 named outputs)")]
    WrongModel,
    #[error("unknown task `{0}` (known: {known})", known = tasks::ALL_TASKS.join(", "))]
    UnknownTask(String),
    #[error(transparent)]
    Dynamics(#[from] RneaError),
}

/// One simulated worker: movement, suit and the model's per-frame data.
pub struct Worker {
    pub id: u32,
    pub suit: Suit,
    state: State,
    data: Data,
    truth: TruthFrame,
}

/// Everything `simulate` computes, without the publishing: deterministic for given
/// arguments, so tests can regenerate what was sent.
pub struct Session {
    pub model: Model,
    pub movement: Movement,
    pub workers: Vec<Worker>,
    pub period_s: f64,
}

impl Session {
    pub fn new(args: &SimConfig) -> Result<Self, SimError> {
        if !(args.rate_hz > 0.0 && args.subjects > 0) {
            return Err(SimError::NotPositive {
                rate_hz: args.rate_hz,
                subjects: args.subjects,
            });
        }
        let model = args.body.build()?;
        if model.nv() != N_JOINT_VARIABLES || model.outputs.len() != N_NAMED_OUTPUTS {
            return Err(SimError::WrongModel);
        }
        let movement = tasks::movement(&args.task, args.seed, args.lead_in_s)
            .ok_or_else(|| SimError::UnknownTask(args.task.clone()))?;
        let noise = args.noise.config();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
        let workers = (args.first_subject..args.first_subject + args.subjects)
            .map(|id| {
                let heading = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
                Worker {
                    id,
                    suit: Suit::new(&model, noise, args.seed ^ (u64::from(id) << 32), heading),
                    state: State::new(&model),
                    data: Data::new(&model),
                    truth: TruthFrame::default(),
                }
            })
            .collect();
        Ok(Session {
            model,
            movement,
            workers,
            period_s: 1.0 / args.rate_hz,
        })
    }

    /// Frame `k` of worker `w` at sensor time `t_ns`: the IMU frame (None: lost) and
    /// the truth.
    pub fn step(
        &mut self,
        w: usize,
        k: u64,
        t_ns: u64,
    ) -> Result<(Option<ImuFrame>, &TruthFrame), RneaError> {
        let (model, movement) = (&self.model, &self.movement);
        let w = &mut self.workers[w];
        let cycle = movement.duration_s().max(self.period_s);
        movement.sample(model, (k as f64 * self.period_s) % cycle, &mut w.state);
        rnea(model, &mut w.data, &w.state)?;
        forward_kinematics(model, &mut w.data, &w.state.q, &Pose::identity());
        let truth = &mut w.truth;
        truth.sequence = k;
        truth.timestamp_ns = t_ns;
        truth.subject_id = w.id;
        truth.q.copy_from_slice(&w.state.q);
        truth.qd.copy_from_slice(&w.state.qd);
        truth.qdd.copy_from_slice(&w.state.qdd);
        truth.base_acc_frame0 = w.state.base.linear_acc_in_frame0.into();
        truth.hand_load_kg = w.state.hand_load_kg;
        truth.tau.copy_from_slice(&w.data.tau);
        truth.named.copy_from_slice(&w.data.named);
        Ok((w.suit.measure(&w.data, k, t_ns, w.id), &w.truth))
    }
}

/// Writes a simulated session to `path` (sensor time from 1 s, nominal spacing).
fn write_file(args: &SimulateArgs, path: &std::path::Path, frames: u64) -> Result<()> {
    use crate::session::format::{Header, Record, SessionWriter};
    if args.subjects != 1 {
        bail!("--out writes one subject's session; drop --subjects");
    }
    let mut session = Session::new(&args.sim_config()?)?;
    let profile = args.body.profile();
    let source = format!(
        "ergostream simulate --task {} --noise {:?} --seed {}",
        args.task, args.noise, args.seed
    )
    .to_lowercase();
    let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = SessionWriter::new(
        std::io::BufWriter::new(file),
        &Header::new(args.first_subject, &profile, &source, args.rate_hz),
    )?;
    let period_ns = (session.period_s * 1e9).round() as u64;
    let mut last_load = f64::NAN;
    for k in 0..frames {
        let t_ns = 1_000_000_000 + k * period_ns;
        let (frame, truth) = session.step(0, k, t_ns)?;
        let truth = *truth;
        if truth.hand_load_kg != last_load {
            last_load = truth.hand_load_kg;
            w.write(&Record::HandLoad(HandLoad {
                timestamp_ns: t_ns,
                subject_id: truth.subject_id,
                reserved: 0,
                kg: last_load,
            }))?;
        }
        if let Some(f) = frame {
            w.write(&Record::Imu(Box::new(f)))?;
        }
        if k.is_multiple_of(args.truth_every.max(1)) {
            w.write(&Record::Truth(Box::new(truth)))?;
        }
    }
    w.flush()?;
    eprintln!(
        "{}: {frames} frames, {} records, {} bytes",
        path.display(),
        w.records,
        w.bytes
    );
    Ok(())
}

pub fn run(args: &SimulateArgs) -> Result<()> {
    if let Some(path) = &args.out {
        let frames = match (args.count, args.duration) {
            (Some(c), Some(d)) => c.min((d * args.rate_hz).round() as u64),
            (Some(c), None) => c,
            (None, Some(d)) => (d * args.rate_hz).round() as u64,
            (None, None) => bail!("--out needs --count or --duration"),
        };
        return write_file(args, path, frames);
    }
    if !(args.speed > 0.0) {
        bail!("--speed must be positive");
    }
    let mut session = Session::new(&args.sim_config()?)?;
    let settings = args.ipc.settings()?;
    let node = settings.node(&format!("ergostream-simulate-{}", std::process::id()))?;
    let mut publishers = Vec::new();
    for w in &session.workers {
        publishers.push((
            StreamPublisher::<ImuFrame>::new(&node, Topic::Imu, w.id)?,
            StreamPublisher::<TruthFrame>::new(&node, Topic::Truth, w.id)?,
            StreamPublisher::<HandLoad>::new(&node, Topic::HandLoad, w.id)?,
        ));
    }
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
    let period_s = session.period_s;
    let last = match (args.count, args.duration) {
        (Some(c), Some(d)) => c.min((d * args.rate_hz).round() as u64),
        (Some(c), None) => c,
        (None, Some(d)) => (d * args.rate_hz).round() as u64,
        (None, None) => u64::MAX,
    };
    let clock0 = monotonic_ns();
    let wall0 = Instant::now();
    let mut busy = Duration::ZERO;
    let mut k: u64 = 0;
    // Frames that started more than one period after their deadline.
    let mut late: u64 = 0;
    let mut last_load = vec![0.0; publishers.len()];
    while k < last {
        let t = k as f64 * period_s;
        if !args.fast {
            let deadline = wall0 + Duration::from_secs_f64(t / args.speed);
            let now = Instant::now();
            if deadline > now {
                if wait(&node, deadline - now) {
                    break;
                }
            } else if now - deadline > Duration::from_secs_f64(period_s / args.speed) {
                late += 1;
            }
        } else if k.is_multiple_of(1000) && wait(&node, Duration::ZERO) {
            break;
        }
        let started = Instant::now();
        // Sensor time: the host's monotonic clock at this frame's deadline.
        let t_ns = clock0 + (t / args.speed * 1e9) as u64;
        for (i, (imu, truth_pub, load_pub)) in publishers.iter().enumerate() {
            let (frame, truth) = session.step(i, k, t_ns)?;
            // The true load, as a scale would report it, whenever it changes.
            if k == 0 || truth.hand_load_kg != last_load[i] {
                last_load[i] = truth.hand_load_kg;
                load_pub.send(&HandLoad {
                    timestamp_ns: t_ns,
                    subject_id: truth.subject_id,
                    reserved: 0,
                    kg: truth.hand_load_kg,
                })?;
            }
            if let Some(mut frame) = frame {
                if args.stamp_at_send {
                    frame.timestamp_ns = monotonic_ns();
                }
                imu.send(&frame)?;
            }
            truth_pub.send(truth)?;
        }
        busy += started.elapsed();
        k += 1;
    }
    let wall = wall0.elapsed().as_secs_f64();
    let per = busy.as_secs_f64() / (k.max(1) as f64 * args.subjects as f64);
    eprintln!(
        "published {k} frames per subject for {} subjects in {wall:.2} s ({late} frames more than a period late); {:.2} us of work per subject-frame ({:.0} subjects per core at {} Hz)",
        args.subjects,
        per * 1e6,
        1.0 / (per * args.rate_hz),
        args.rate_hz
    );
    Ok(())
}

/// Sleeps on the node (which wakes on SIGINT/SIGTERM); true when asked to stop.
fn wait(node: &iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>, d: Duration) -> bool {
    // Both failures (Interrupt, TerminationRequest) mean a signal arrived.
    let stop: Result<(), NodeWaitFailure> = node.wait(d);
    stop.is_err()
}
