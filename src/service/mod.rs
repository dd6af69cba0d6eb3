//! The service: per subject, one blocking task takes the IMU stream in (ingest
//! checks), runs the pipeline and publishes joints, loads, alerts and the cumulative
//! load; it listens to the hand-load and control topics. A gateway's subjects are
//! served by a pool of workers instead ([`gateway`]). A tokio runtime supervises the
//! tasks; the caller decides when to stop (a signal, a timer, a test).
//!
//! Each subject's frames come from one source at a time ([`source`]): a second
//! publisher's frames are dropped with a warning naming both, and a new source (a
//! restart, another publisher after the first stopped) gets the calibration in use only
//! provisionally, until its first still N-pose keeps or replaces it
//! ([`SubjectPipeline::new_source`]).

pub mod config;
pub mod describe;
pub mod gateway;
pub mod messages;
pub mod source;
pub mod subject;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use ergostream_proto::{
    AlertEvent, Control, CumulativeLoad, HandLoad, ImuFrame, JointFrame, LiftEvent, LoadFrame, ScoreFrame,
    Topic,
};
use iceoryx2::prelude::{ipc, CallbackProgression, Node};

pub use config::{InvalidConfig, ServiceConfig, ServiceConfigError, SubjectConfig};
pub use messages::{alert_event, fill_outputs};

use crate::dynamics::{Data, RneaError};
use crate::ingest::{run_stream, StreamEvent};
use crate::ipc::{IpcError, IpcFrameError, IpcSettings, IpcSetupError, StreamPublisher, StreamSubscriber};
use crate::model::Model;
use crate::pipeline::recording_run::Reason;
use crate::pipeline::{PipelineConfig, PipelineError};
use crate::support::clock::monotonic_ns;
use subject::{Gone, Outputs, SubjectTask};

/// What one subject's task saw, reported at exit.
#[derive(Debug, Default, Clone, Copy)]
pub struct SubjectReport {
    pub subject: u32,
    pub received: u64,
    /// Frames the checks of ingest refused, and per [`Reason`] (indexed `reason as usize`).
    pub rejected: u64,
    pub rejected_by: [u64; Reason::ALL.len()],
    /// Frames missing from the stream (sequence gaps), and the gaps.
    pub lost: u64,
    pub gaps: u64,
    pub outputs: u64,
    pub alerts: u64,
    /// Calibrations made (first, requested, and replacing an inherited one).
    pub calibrations: u64,
    /// IMU sources the frames came from, one after the other.
    pub sources: u64,
    /// Calibrations a new source's still window confirmed and kept.
    pub calibrations_verified: u64,
    /// Calibrations a new source's still window replaced (also in `calibrations`).
    pub calibrations_replaced: u64,
    /// Outputs flagged `UNVERIFIED_CALIBRATION`.
    pub unverified_outputs: u64,
    /// Second publishers seen while a source was live, and their frames, dropped.
    pub second_publishers: u64,
    pub second_publisher_frames: u64,
    /// Lifts scored by the NIOSH equation.
    pub lifts: u64,
    /// Hand-load messages refused as implausible ([`ergostream_proto::plausible`]).
    pub hand_loads_refused: u64,
}

/// Why one subject's task stopped.
#[derive(Debug, thiserror::Error)]
pub enum SubjectTaskError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("setting up the pipeline")]
    Pipeline(#[from] PipelineError),
    #[error("setting up the pipeline")]
    Wire(#[from] messages::WireError),
    #[error("Newton-Euler")]
    Dynamics(#[from] RneaError),
}

/// Why the service stopped other than by request.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error("configuration")]
    Config(#[from] InvalidConfig),
    #[error(
        "{what} is already served by another running service ({publishers} publishers of its loads): \
         stop that one first, or allow a second service (`run --allow-second-service`, or \
         `allow_second_service = true`), and every load and alert comes out twice"
    )]
    AlreadyServed { what: String, publishers: usize },
    #[error("subject {subject}")]
    Subject {
        subject: u32,
        #[source]
        source: SubjectTaskError,
    },
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("gateway `{gateway}`, worker {worker}")]
    Gateway {
        gateway: String,
        worker: usize,
        #[source]
        source: IpcError,
    },
    #[error("subject task failed")]
    Task(#[from] tokio::task::JoinError),
}

/// A subject's own output topics.
pub struct SubjectTopics {
    pub joints: StreamPublisher<JointFrame>,
    pub loads: StreamPublisher<LoadFrame>,
    pub alerts: StreamPublisher<AlertEvent>,
    pub cumulative: StreamPublisher<CumulativeLoad>,
    pub scores: StreamPublisher<ScoreFrame>,
    pub lifts: StreamPublisher<LiftEvent>,
    frames: Box<(JointFrame, LoadFrame)>,
}

impl SubjectTopics {
    pub fn new(node: &Node<ipc::Service>, subject: u32) -> Result<Self, IpcError> {
        Ok(SubjectTopics {
            joints: StreamPublisher::new(node, Topic::Joints, subject)?,
            loads: StreamPublisher::new(node, Topic::Loads, subject)?,
            alerts: StreamPublisher::new(node, Topic::Alerts, subject)?,
            cumulative: StreamPublisher::new(node, Topic::Cumulative, subject)?,
            scores: StreamPublisher::new(node, Topic::Scores, subject)?,
            lifts: StreamPublisher::new(node, Topic::Lifts, subject)?,
            frames: Box::default(),
        })
    }
}

impl Outputs for SubjectTopics {
    fn frames(&mut self) -> (&mut JointFrame, &mut LoadFrame) {
        let (joints, loads) = &mut *self.frames;
        (joints, loads)
    }
    fn publish_frames(&mut self) -> Result<(), IpcFrameError> {
        self.joints.send(&self.frames.0)?;
        self.loads.send(&self.frames.1).map(drop)
    }
    fn alert(&mut self, alert: &AlertEvent) -> Result<(), IpcFrameError> {
        self.alerts.send(alert).map(drop)
    }
    fn cumulative(&mut self, cumulative: &CumulativeLoad) -> Result<(), IpcFrameError> {
        self.cumulative.send(cumulative).map(drop)
    }
    fn scores(&mut self, scores: &ScoreFrame) -> Result<(), IpcFrameError> {
        self.scores.send(scores).map(drop)
    }
    fn lift(&mut self, lift: &LiftEvent) -> Result<(), IpcFrameError> {
        self.lifts.send(lift).map(drop)
    }
}

/// Serves one subject on its own topics until `stop` turns true.
pub fn serve_subject(
    settings: &IpcSettings,
    model: &Model,
    config: PipelineConfig,
    cumulative_period_s: f64,
    subject: u32,
    stop: &AtomicBool,
) -> Result<SubjectReport, SubjectTaskError> {
    let node = settings.node(&format!("ergostream-run-{}-{subject}", std::process::id()))?;
    let imu = StreamSubscriber::<ImuFrame>::new(&node, Topic::Imu, subject)?;
    let hand_load = StreamSubscriber::<HandLoad>::new(&node, Topic::HandLoad, subject)?;
    let control = StreamSubscriber::<Control>::new(&node, Topic::Control, subject)?;
    let mut out = SubjectTopics::new(&node, subject)?;
    let mut task = SubjectTask::new(model, config, cumulative_period_s, subject)?;
    let mut data = Data::new(model);
    let end = run_stream(&node, &imu, Some(stop), |event| -> Result<_, SubjectTaskError> {
        match event {
            StreamEvent::Frame(frame) | StreamEvent::History(frame) => {
                // Side channels first: their messages are stamped in sensor time.
                while let Ok(Some(h)) = hand_load.receive() {
                    task.hand_load(&h);
                }
                while let Ok(Some(c)) = control.receive() {
                    task.control(&c);
                }
                task.frame(
                    model,
                    frame,
                    imu.last_origin(),
                    monotonic_ns(),
                    &mut data,
                    &mut out,
                )?;
            }
            StreamEvent::Live => task.live(),
            StreamEvent::Lost => task.gone(Gone::Lost, &mut out)?,
            StreamEvent::Died => task.gone(Gone::Died, &mut out)?,
        }
        Ok(CallbackProgression::Continue)
    })?;
    tracing::info!(subject, ?end, "stopped");
    Ok(task.report)
}

/// Starts one blocking task per subject (from a gateway: one per worker) and waits for
/// them. `shutdown` resolving (a signal, a timer, a test's request) sets `stop`, and so
/// does one task failing: the others stop at once and the first failure is returned.
/// Refuses to serve what another running service serves: its loads have publishers.
/// With `allow_second_service` it warns instead.
fn refuse_second_service(settings: &IpcSettings, config: &ServiceConfig) -> Result<(), ServiceError> {
    let node = settings.node(&format!("ergostream-run-check-{}", std::process::id()))?;
    crate::ipc::sweep_dead_nodes(&node);
    let served: Vec<(String, usize)> = match &config.gateway {
        Some(g) => vec![(
            format!("gateway `{g}`"),
            crate::ipc::gateway_publishers::<LoadFrame>(&node, Topic::Loads, g)?,
        )],
        None => config
            .subjects
            .iter()
            .map(|&s| {
                Ok((
                    format!("subject {s}"),
                    crate::ipc::stream_publishers::<LoadFrame>(&node, Topic::Loads, s)?,
                ))
            })
            .collect::<Result<_, IpcSetupError>>()?,
    };
    for (what, publishers) in served.into_iter().filter(|(_, n)| *n > 0) {
        if !config.allow_second_service {
            return Err(ServiceError::AlreadyServed { what, publishers });
        }
        tracing::warn!(
            "{what} is already served by another running service ({publishers} publishers of its loads); serving it too, as allowed: every load and alert comes out twice"
        );
    }
    Ok(())
}

pub async fn supervise(
    settings: IpcSettings,
    model: Arc<Model>,
    config: ServiceConfig,
    stop: Arc<AtomicBool>,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<Vec<SubjectReport>, ServiceError> {
    config.validate()?;
    let filter = config.filter_choice()?;
    let root = config.root_choice()?;
    let headings = config.heading_mode()?;
    let mut tasks = tokio::task::JoinSet::new();
    let pipeline_of = |subject| PipelineConfig {
        filter,
        root,
        limits: config.limits_for(subject),
        layout: config.layout_for(subject),
        ergonomics: config.ergonomics_for(subject),
        headings,
        ..PipelineConfig::default()
    };
    let period = config.cumulative_period_s;
    refuse_second_service(&settings, &config)?;
    match &config.gateway {
        Some(gateway) => {
            let workers = config.worker_count();
            let served = Arc::new(config.subjects.clone());
            for worker in 0..workers {
                let spec = gateway::ShardSpec {
                    gateway: gateway.clone(),
                    worker,
                    subjects: config
                        .subjects
                        .iter()
                        .skip(worker)
                        .step_by(workers)
                        .map(|&s| (s, pipeline_of(s)))
                        .collect(),
                    served: served.clone(),
                    cumulative_period_s: period,
                };
                let (settings, model, stop) = (settings.clone(), model.clone(), stop.clone());
                tasks.spawn_blocking(move || gateway::serve_shard(&settings, &model, &spec, &stop));
            }
        }
        None => {
            // Seven topics per subject, subscribed or published.
            crate::ipc::reserve_open_files(config.subjects.len(), 10)?;
            for &subject in &config.subjects {
                let pipeline = pipeline_of(subject);
                let (settings, model, stop) = (settings.clone(), model.clone(), stop.clone());
                tasks.spawn_blocking(move || {
                    serve_subject(&settings, &model, pipeline, period, subject, &stop)
                        .map(|r| vec![r])
                        .map_err(|source| ServiceError::Subject { subject, source })
                });
            }
        }
    }
    tracing::info!(
        subjects = ?config.subjects,
        filter = config.filter,
        "serving"
    );
    let watcher = {
        let stop = stop.clone();
        tokio::spawn(async move {
            shutdown.await;
            stop.store(true, Ordering::Relaxed);
        })
    };
    let mut reports = Vec::new();
    let mut first_error = None;
    // In completion order: one subject failing stops the others at once.
    while let Some(done) = tasks.join_next().await {
        let failed = match done {
            Ok(Ok(r)) => {
                reports.extend(r);
                None
            }
            Ok(Err(e)) => Some(e),
            Err(e) => Some(ServiceError::Task(e)),
        };
        if let Some(e) = failed {
            tracing::error!(
                "{}; stopping the other subjects",
                crate::support::text::error_chain(&e)
            );
            stop.store(true, Ordering::Relaxed);
            first_error.get_or_insert(e);
        }
    }
    reports.sort_by_key(|r| r.subject);
    watcher.abort();
    match first_error {
        Some(e) => Err(e),
        None => Ok(reports),
    }
}

crate::ipc::ipc_error_from!(SubjectTaskError, ServiceError);
