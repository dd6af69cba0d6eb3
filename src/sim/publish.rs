//! The simulator: suits on simulated workers ([`Simulation`], deterministic), published
//! over iceoryx2 at 100 Hz on absolute deadlines with ground truth on the truth topic
//! ([`publish`]), or written to a session file ([`write_session`]).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ergostream_proto::{HandLoad, ImuFrame, Topic, TruthFrame, N_JOINT_VARIABLES, N_NAMED_OUTPUTS};
use iceoryx2::prelude::{ipc, Node};
use rand::{Rng, SeedableRng};

use crate::dynamics::{forward_kinematics, rnea, Data, Pose, RneaError, State};
use crate::ipc::{sleep_until, GatewayPublisher, IpcError, StreamPublisher};
use crate::model::layout::SensorLayout;
use crate::model::spec::{BodyError, BodySpec};
use crate::model::Model;
use crate::sim::suit::{
    HeadingErrors, Noise, Suit, HEADING_DRIFT_RANGE_DEG_PER_MIN, HEADING_OFFSET_RANGE_DEG,
};
use crate::sim::tasks;
use crate::sim::Movement;
use crate::support::clock::{monotonic_ns, PACING_SPEED_RANGE};
use crate::support::text::Shown;

/// Frame rates the simulator accepts, Hz: body-worn IMU suits stream at 30-240 Hz
/// (Movella DOT 30/60/120, Xsens MVN 60/120/240) and raw inertial sensors up to 1 kHz.
pub const RATE_RANGE_HZ: std::ops::RangeInclusive<f64> = 1.0..=1000.0;
/// Still N-pose lead-ins accepted, s: none up to ten minutes.
pub const LEAD_IN_RANGE_S: std::ops::RangeInclusive<f64> = 0.0..=600.0;
/// Workers one simulator process publishes: the thousand per host the service is
/// sized for (each costs three publish-subscribe and three event services); run
/// several simulators for more.
pub const MAX_SUBJECTS: u32 = 1000;

/// What to simulate: the movement, the workers and their suits.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Movement (see [`tasks::ALL_TASKS`]); repeats.
    pub task: String,
    /// Number of workers; subject ids run from `first_subject`.
    pub subjects: u32,
    pub first_subject: u32,
    pub noise: Noise,
    /// Per-sensor heading errors on top of `noise`.
    pub headings: HeadingErrors,
    pub seed: u64,
    /// Still N-pose before each repetition of a task, s.
    pub lead_in_s: f64,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    pub body: BodySpec,
    /// The sensors the suits wear.
    pub layout: SensorLayout,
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
            headings: HeadingErrors::default(),
            seed,
            lead_in_s: 2.0,
            rate_hz: 100.0,
            body,
            layout: SensorLayout::FULL,
        }
    }
}

impl SimConfig {
    /// Refuses values outside [`RATE_RANGE_HZ`], [`LEAD_IN_RANGE_S`], 1..=[`MAX_SUBJECTS`],
    /// the heading errors' ranges and subject ids past `u32::MAX`.
    pub fn validate(&self) -> Result<(), SimError> {
        let check = |field, value: f64, range: &std::ops::RangeInclusive<f64>, why| {
            if range.contains(&value) {
                Ok(())
            } else {
                Err(SimError::OutOfRange {
                    field,
                    value,
                    min: *range.start(),
                    max: *range.end(),
                    why,
                })
            }
        };
        check("rate", self.rate_hz, &RATE_RANGE_HZ, "Hz, as IMU suits stream")?;
        check("lead-in", self.lead_in_s, &LEAD_IN_RANGE_S, "s of still N-pose")?;
        check(
            "heading offset",
            self.headings.offset_deg,
            &HEADING_OFFSET_RANGE_DEG,
            "deg, largest per sensor",
        )?;
        if let Some(d) = self.headings.drift_deg_per_min {
            check(
                "heading drift",
                d,
                &HEADING_DRIFT_RANGE_DEG_PER_MIN,
                "deg/min, largest per sensor",
            )?;
        }
        check(
            "subjects",
            f64::from(self.subjects),
            &(1.0..=f64::from(MAX_SUBJECTS)),
            "workers per simulator process",
        )?;
        let last = u64::from(self.first_subject) + u64::from(self.subjects) - 1;
        check(
            "last subject id",
            last as f64,
            &(0.0..=f64::from(u32::MAX)),
            "subject ids are 32-bit",
        )
    }
}

/// Why a simulation could not be set up or stepped.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("{field} {}: must be between {min} and {max} ({why})", Shown(*value))]
    OutOfRange {
        field: &'static str,
        value: f64,
        min: f64,
        max: f64,
        why: &'static str,
    },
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
pub struct Simulation {
    pub model: Model,
    pub movement: Movement,
    pub workers: Vec<Worker>,
    pub period_s: f64,
}

impl Simulation {
    pub fn new(args: &SimConfig) -> Result<Self, SimError> {
        args.validate()?;
        let model = args.body.build()?;
        if model.nv() != N_JOINT_VARIABLES || model.outputs.len() != N_NAMED_OUTPUTS {
            return Err(SimError::WrongModel);
        }
        let movement = tasks::movement(&args.task, args.seed, args.lead_in_s)
            .ok_or_else(|| SimError::UnknownTask(args.task.clone()))?;
        let noise = args.headings.apply(args.noise.config());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
        let workers = (args.first_subject..args.first_subject + args.subjects)
            .map(|id| {
                let heading = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
                Worker {
                    id,
                    suit: Suit::new(&model, noise, args.seed ^ (u64::from(id) << 32), heading)
                        .with_layout(args.layout),
                    state: State::new(&model),
                    data: Data::new(&model),
                    truth: TruthFrame::default(),
                }
            })
            .collect();
        Ok(Simulation {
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
        truth.base_acc_frame0 = w.state.base.linear_acc_in_base.into();
        truth.hand_load_kg = w.state.hand_load_kg;
        truth.tau.copy_from_slice(&w.data.tau);
        truth.named.copy_from_slice(&w.data.named);
        Ok((w.suit.measure(&w.data, k, t_ns, w.id), &w.truth))
    }
}

/// Why a simulated session could not be written.
#[derive(Debug, thiserror::Error)]
pub enum SimWriteError {
    #[error("a session file holds one subject; {0} asked for")]
    Subjects(u32),
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Output(#[from] crate::support::files::WriteError),
    #[error("writing {file}")]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// What a written session holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Written {
    pub frames: u64,
    pub records: u64,
    pub bytes: u64,
}

/// Writes `frames` frames of a simulated session to `path` (sensor time from 1 s,
/// nominal spacing), with the truth of every `truth_every`-th frame; an existing
/// `path` only with `force` (see [`crate::support::files`]).
pub fn write_session(
    config: &SimConfig,
    path: &Path,
    frames: u64,
    truth_every: u64,
    force: bool,
) -> Result<Written, SimWriteError> {
    use crate::ergo::format::{Header, Record, SessionWriter};
    use crate::support::files::{check_outputs, Output};
    if config.subjects != 1 {
        return Err(SimWriteError::Subjects(config.subjects));
    }
    let inputs: Vec<&Path> = config.body.model.as_deref().into_iter().collect();
    check_outputs(&inputs, &[path], force)?;
    let mut session = Simulation::new(config)?;
    let mut source = format!(
        "ergostream simulate --task {} --noise {} --seed {}",
        config.task,
        config.noise.name(),
        config.seed
    )
    .to_lowercase();
    source.push_str(&config.headings.options());
    if config.layout != SensorLayout::FULL {
        source.push_str(&format!(" --layout {}", config.layout.label()));
    }
    let io = |source: std::io::Error| SimWriteError::Io {
        file: path.into(),
        source,
    };
    let mut out = Output::create(path)?;
    let mut w = SessionWriter::new(
        &mut out,
        &Header::new(
            config.first_subject,
            &config.body.profile(),
            &source,
            config.rate_hz,
        )
        .with_layout(config.layout),
    )
    .map_err(io)?;
    let period_ns = (session.period_s * 1e9).round() as u64;
    let mut last_load = f64::NAN;
    for k in 0..frames {
        let t_ns = 1_000_000_000 + k * period_ns;
        let (frame, truth) = session.step(0, k, t_ns).map_err(SimError::from)?;
        let truth = *truth;
        if truth.hand_load_kg != last_load {
            last_load = truth.hand_load_kg;
            w.write(&Record::HandLoad(HandLoad {
                timestamp_ns: t_ns,
                subject_id: truth.subject_id,
                reserved: 0,
                kg: last_load,
            }))
            .map_err(io)?;
        }
        if let Some(f) = frame {
            w.write(&Record::Imu(Box::new(f))).map_err(io)?;
        }
        if k.is_multiple_of(truth_every.max(1)) {
            w.write(&Record::Truth(Box::new(truth))).map_err(io)?;
        }
    }
    w.flush().map_err(io)?;
    let written = Written {
        frames,
        records: w.records,
        bytes: w.bytes,
    };
    drop(w);
    out.commit()?;
    Ok(written)
}

/// How frames are paced when published.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pacing {
    /// Simulated seconds per wall-clock second.
    pub speed: f64,
    /// As fast as possible (no pacing).
    pub fast: bool,
    /// Stamp frames with the moment they are sent instead of their deadline.
    pub stamp_at_send: bool,
    /// Frames per subject; `u64::MAX`: until stopped.
    pub frames: u64,
}

/// Why publishing stopped early.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    #[error("speed {}: must be between 0.01 and 1000 (simulated seconds per second)", Shown(*.0))]
    Speed(f64),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Dynamics(#[from] RneaError),
}

/// What publishing did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Published {
    /// Frames per subject.
    pub frames: u64,
    /// Frames that started more than one period after their deadline.
    pub late: u64,
    pub wall_s: f64,
    /// Time spent computing and sending, per subject-frame, s.
    pub work_per_subject_frame_s: f64,
    /// Of which sending (IMU frame, truth, hand load, notifications), s.
    pub send_per_subject_frame_s: f64,
}

/// Where the frames go (one per run: its size does not matter).
#[allow(clippy::large_enum_variant)]
enum Sinks {
    /// Each subject's own topics: IMU frames, truth, hand loads.
    Topics(
        Vec<(
            StreamPublisher<ImuFrame>,
            StreamPublisher<TruthFrame>,
            StreamPublisher<HandLoad>,
        )>,
    ),
    /// A gateway's streams, one slice per topic per frame period.
    Gateway {
        imu: (GatewayPublisher<ImuFrame>, Vec<ImuFrame>),
        truth: (GatewayPublisher<TruthFrame>, Vec<TruthFrame>),
        hand_load: (GatewayPublisher<HandLoad>, Vec<HandLoad>),
    },
}

/// Publishes the session's workers (IMU frames, truth, the true hand load when it
/// changes) on `node` on absolute deadlines, on their own topics or on `gateway`'s
/// streams, until `pacing.frames`, SIGINT/SIGTERM (the node's signal handling) or
/// `stop`.
pub fn publish(
    node: &Node<ipc::Service>,
    session: &mut Simulation,
    pacing: Pacing,
    gateway: Option<&str>,
    stop: &AtomicBool,
) -> Result<Published, PublishError> {
    if !PACING_SPEED_RANGE.contains(&pacing.speed) {
        return Err(PublishError::Speed(pacing.speed));
    }
    let n = session.workers.len();
    let nothing = Published {
        frames: 0,
        late: 0,
        wall_s: 0.0,
        work_per_subject_frame_s: 0.0,
        send_per_subject_frame_s: 0.0,
    };
    let mut sinks = match gateway {
        Some(g) => Sinks::Gateway {
            imu: (GatewayPublisher::new(node, Topic::Imu, g)?, Vec::with_capacity(n)),
            truth: (
                GatewayPublisher::new(node, Topic::Truth, g)?,
                Vec::with_capacity(n),
            ),
            hand_load: (
                GatewayPublisher::new(node, Topic::HandLoad, g)?,
                Vec::with_capacity(n),
            ),
        },
        None => {
            // IMU frames, truth and hand loads.
            crate::ipc::reserve_open_files(n, 3)?;
            let mut publishers = Vec::new();
            for w in &session.workers {
                // A termination request while the services open ends the run before it
                // starts.
                if stop.load(Ordering::Relaxed) || sleep_until(node, Instant::now()) {
                    return Ok(nothing);
                }
                publishers.push((
                    StreamPublisher::<ImuFrame>::new(node, Topic::Imu, w.id)?,
                    StreamPublisher::<TruthFrame>::new(node, Topic::Truth, w.id)?,
                    StreamPublisher::<HandLoad>::new(node, Topic::HandLoad, w.id)?,
                ));
            }
            Sinks::Topics(publishers)
        }
    };
    let period_s = session.period_s;
    let clock0 = monotonic_ns();
    let wall0 = Instant::now();
    let (mut busy, mut sending) = (Duration::ZERO, Duration::ZERO);
    let mut k: u64 = 0;
    let mut late: u64 = 0;
    let mut last_load = vec![0.0; n];
    while k < pacing.frames && !stop.load(Ordering::Relaxed) {
        let t = k as f64 * period_s;
        if !pacing.fast {
            let deadline = wall0 + Duration::from_secs_f64(t / pacing.speed);
            let now = Instant::now();
            if deadline <= now && now - deadline > Duration::from_secs_f64(period_s / pacing.speed) {
                late += 1;
            }
            // A frame behind its deadline still looks for a termination request.
            if sleep_until(node, deadline.max(now)) {
                break;
            }
        } else if k.is_multiple_of(1000) && sleep_until(node, Instant::now()) {
            break;
        }
        let started = Instant::now();
        // Sensor time: the host's monotonic clock at this frame's deadline.
        let t_ns = clock0 + (t / pacing.speed * 1e9) as u64;
        for (i, last) in last_load.iter_mut().enumerate() {
            let (frame, truth) = session.step(i, k, t_ns)?;
            let sent = Instant::now();
            // The true load, as a scale would report it, whenever it changes.
            let load = (k == 0 || truth.hand_load_kg != *last).then(|| {
                *last = truth.hand_load_kg;
                HandLoad {
                    timestamp_ns: t_ns,
                    subject_id: truth.subject_id,
                    reserved: 0,
                    kg: truth.hand_load_kg,
                }
            });
            let frame = frame.map(|mut f| {
                if pacing.stamp_at_send {
                    f.timestamp_ns = monotonic_ns();
                }
                f
            });
            match &mut sinks {
                Sinks::Topics(p) => {
                    let (imu, truth_pub, load_pub) = &p[i];
                    if let Some(l) = &load {
                        load_pub.send(l)?;
                    }
                    if let Some(f) = &frame {
                        imu.send(f)?;
                    }
                    truth_pub.send(truth)?;
                }
                Sinks::Gateway {
                    imu,
                    truth: t,
                    hand_load,
                } => {
                    hand_load.1.extend(load);
                    imu.1.extend(frame);
                    t.1.push(*truth);
                }
            }
            sending += sent.elapsed();
        }
        if let Sinks::Gateway {
            imu,
            truth,
            hand_load,
        } = &mut sinks
        {
            let sent = Instant::now();
            // Hand loads first: the service takes them before the frames they apply to.
            hand_load.0.send(&hand_load.1)?;
            hand_load.1.clear();
            imu.0.send(&imu.1)?;
            imu.1.clear();
            truth.0.send(&truth.1)?;
            truth.1.clear();
            sending += sent.elapsed();
        }
        busy += started.elapsed();
        k += 1;
    }
    Ok(Published {
        frames: k,
        late,
        wall_s: wall0.elapsed().as_secs_f64(),
        work_per_subject_frame_s: busy.as_secs_f64() / (k.max(1) as f64 * n.max(1) as f64),
        send_per_subject_frame_s: sending.as_secs_f64() / (k.max(1) as f64 * n.max(1) as f64),
    })
}

crate::ipc::ipc_error_from!(PublishError);
