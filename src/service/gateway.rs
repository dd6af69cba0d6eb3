//! Serving a gateway's subjects: a fixed pool of workers, each serving a shard of the
//! subjects from one WaitSet. A worker wakes once per IMU slice (many subjects' frames
//! in one sample), runs each of its subjects' pipeline on the frames it holds and
//! publishes their outputs as one slice per topic, so one wake-up and a handful of
//! notifications serve a hundred frames.
//!
//! Lost sources are found by the time of each subject's last frame, checked every
//! [`LOST_CHECK`]; a dead publisher by iceoryx2's dead-node event on the IMU stream
//! and then, per subject, by whether its source's process still exists.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use ergostream_proto::{
    AlertEvent, Control, CumulativeLoad, HandLoad, ImuFrame, JointFrame, LiftEvent, LoadFrame, ScoreFrame,
    Topic,
};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use super::subject::{Gone, Outputs, SubjectTask};
use super::{ServiceError, SubjectReport, SubjectTaskError};
use crate::dynamics::Data;
use crate::ipc::{
    sweep_dead_nodes, GatewayPublisher, GatewaySubscriber, IpcError, IpcFrameError, IpcSettings,
    IpcSetupError, Origin, SOURCE_LOST_AFTER,
};
use crate::model::Model;
use crate::pipeline::PipelineConfig;
use crate::support::clock::monotonic_ns;

/// How often a worker looks for lost sources (and a stop request) while no frame comes.
pub const LOST_CHECK: Duration = Duration::from_millis(50);
/// Subjects not served here whose frames are reported, once each.
const UNKNOWN_SUBJECTS_REPORTED: usize = 64;

/// A worker's outputs of one wake, published as one slice per topic.
struct Batch {
    /// The joints and loads being written for one subject.
    frames: Box<(JointFrame, LoadFrame)>,
    joints: (GatewayPublisher<JointFrame>, Vec<JointFrame>),
    loads: (GatewayPublisher<LoadFrame>, Vec<LoadFrame>),
    alerts: (GatewayPublisher<AlertEvent>, Vec<AlertEvent>),
    cumulative: (GatewayPublisher<CumulativeLoad>, Vec<CumulativeLoad>),
    scores: (GatewayPublisher<ScoreFrame>, Vec<ScoreFrame>),
    lifts: (GatewayPublisher<LiftEvent>, Vec<LiftEvent>),
}

/// Stages `value`, sending what is staged first when the buffer is full (it never grows).
fn stage<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    (publisher, staged): &mut (GatewayPublisher<T>, Vec<T>),
    value: &T,
) -> Result<(), IpcFrameError> {
    if staged.len() == staged.capacity() {
        publisher.send(staged)?;
        staged.clear();
    }
    staged.push(*value);
    Ok(())
}

fn flush<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    (publisher, staged): &mut (GatewayPublisher<T>, Vec<T>),
) -> Result<(), IpcFrameError> {
    publisher.send(staged)?;
    staged.clear();
    Ok(())
}

impl Batch {
    fn new(node: &Node<ipc::Service>, gateway: &str, subjects: usize) -> Result<Self, IpcSetupError> {
        let n = subjects.max(1);
        Ok(Batch {
            frames: Box::default(),
            joints: (
                GatewayPublisher::new(node, Topic::Joints, gateway)?,
                Vec::with_capacity(n),
            ),
            loads: (
                GatewayPublisher::new(node, Topic::Loads, gateway)?,
                Vec::with_capacity(n),
            ),
            alerts: (
                GatewayPublisher::new(node, Topic::Alerts, gateway)?,
                Vec::with_capacity(4 * n),
            ),
            cumulative: (
                GatewayPublisher::new(node, Topic::Cumulative, gateway)?,
                Vec::with_capacity(n),
            ),
            scores: (
                GatewayPublisher::new(node, Topic::Scores, gateway)?,
                Vec::with_capacity(n),
            ),
            lifts: (
                GatewayPublisher::new(node, Topic::Lifts, gateway)?,
                Vec::with_capacity(n),
            ),
        })
    }

    fn flush(&mut self) -> Result<(), IpcFrameError> {
        flush(&mut self.joints)?;
        flush(&mut self.loads)?;
        flush(&mut self.alerts)?;
        flush(&mut self.cumulative)?;
        flush(&mut self.scores)?;
        flush(&mut self.lifts)
    }
}

impl Outputs for Batch {
    fn frames(&mut self) -> (&mut JointFrame, &mut LoadFrame) {
        let (joints, loads) = &mut *self.frames;
        (joints, loads)
    }
    fn publish_frames(&mut self) -> Result<(), IpcFrameError> {
        stage(&mut self.joints, &self.frames.0)?;
        stage(&mut self.loads, &self.frames.1)
    }
    fn alert(&mut self, alert: &AlertEvent) -> Result<(), IpcFrameError> {
        stage(&mut self.alerts, alert)
    }
    fn cumulative(&mut self, cumulative: &CumulativeLoad) -> Result<(), IpcFrameError> {
        stage(&mut self.cumulative, cumulative)
    }
    fn scores(&mut self, scores: &ScoreFrame) -> Result<(), IpcFrameError> {
        stage(&mut self.scores, scores)
    }
    fn lift(&mut self, lift: &LiftEvent) -> Result<(), IpcFrameError> {
        stage(&mut self.lifts, lift)
    }
}

/// Whether the process that published with `origin` still exists (unknown: no).
fn alive(origin: Option<Origin>) -> bool {
    match origin.and_then(|o| o.pid) {
        // SAFETY: kill(2) with signal 0 only checks that the process exists.
        Some(pid) => unsafe { libc::kill(pid, 0) == 0 || *libc::__errno_location() == libc::EPERM },
        None => false,
    }
}

/// One shard's subjects and their stream state.
struct Shard {
    tasks: Vec<SubjectTask>,
    /// Subject id → index in `tasks`.
    index: ahash::AHashMap<u32, usize>,
    /// Subject ids every worker serves (to tell another shard's from a stranger's).
    served: ahash::AHashSet<u32>,
    last_frame_ns: Vec<u64>,
    /// Frames are coming (not lost).
    live: Vec<bool>,
    /// A source is in use whose death was not reported yet.
    attached: Vec<bool>,
    /// Strangers reported (by the first worker only).
    unknown: ahash::AHashSet<u32>,
    /// The Newton–Euler results of the subject being processed (one for the shard:
    /// see [`crate::pipeline::SubjectPipeline::process`]).
    data: Data,
    report_unknown: bool,
}

impl Shard {
    fn task(&mut self, subject: u32) -> Option<usize> {
        let i = self.index.get(&subject).copied();
        if i.is_none()
            && self.report_unknown
            && !self.served.contains(&subject)
            && self.unknown.len() < UNKNOWN_SUBJECTS_REPORTED
            && self.unknown.insert(subject)
        {
            tracing::warn!(
                subject,
                "frames for a subject this service does not serve: ignored"
            );
        }
        i
    }

    fn lost(&mut self, now_ns: u64, out: &mut Batch) -> Result<(), ServiceError> {
        let after = SOURCE_LOST_AFTER.as_nanos() as u64;
        for i in 0..self.tasks.len() {
            if self.live[i] && now_ns.saturating_sub(self.last_frame_ns[i]) >= after {
                self.live[i] = false;
                let t = &mut self.tasks[i];
                t.gone(Gone::Lost, out).map_err(|e| failed(t.subject, e))?;
            }
        }
        Ok(())
    }

    fn died(&mut self, out: &mut Batch) -> Result<(), ServiceError> {
        for i in 0..self.tasks.len() {
            let t = &mut self.tasks[i];
            if self.attached[i] && !alive(t.source.flatten()) {
                self.live[i] = false;
                self.attached[i] = false;
                t.gone(Gone::Died, out).map_err(|e| failed(t.subject, e))?;
            }
        }
        Ok(())
    }
}

fn failed(subject: u32, source: SubjectTaskError) -> ServiceError {
    ServiceError::Subject { subject, source }
}

/// What one worker serves.
pub struct ShardSpec {
    pub gateway: String,
    pub worker: usize,
    /// Subject id and pipeline configuration of each subject of the shard.
    pub subjects: Vec<(u32, PipelineConfig)>,
    /// The subjects of every worker.
    pub served: std::sync::Arc<Vec<u32>>,
    pub cumulative_period_s: f64,
}

/// Serves a shard of a gateway's subjects until `stop` turns true.
pub fn serve_shard(
    settings: &IpcSettings,
    model: &Model,
    spec: &ShardSpec,
    stop: &AtomicBool,
) -> Result<Vec<SubjectReport>, ServiceError> {
    let (gateway, worker, shard) = (spec.gateway.as_str(), spec.worker, &spec.subjects);
    let cumulative_period_s = spec.cumulative_period_s;
    let setup = |source: IpcError| ServiceError::Gateway {
        gateway: gateway.into(),
        worker,
        source,
    };
    let node = settings
        .node(&format!("ergostream-run-{}-w{worker}", std::process::id()))
        .map_err(|e| setup(e.into()))?;
    let imu = GatewaySubscriber::<ImuFrame>::new(&node, Topic::Imu, gateway).map_err(|e| setup(e.into()))?;
    let hand_load =
        GatewaySubscriber::<HandLoad>::new(&node, Topic::HandLoad, gateway).map_err(|e| setup(e.into()))?;
    let control =
        GatewaySubscriber::<Control>::new(&node, Topic::Control, gateway).map_err(|e| setup(e.into()))?;
    let mut out = Batch::new(&node, gateway, shard.len()).map_err(|e| setup(e.into()))?;
    let mut tasks: Vec<SubjectTask> = Vec::with_capacity(shard.len());
    for &(subject, config) in shard {
        let mut task =
            SubjectTask::new(model, config, cumulative_period_s, subject).map_err(|e| failed(subject, e))?;
        if let Some(first) = tasks.first() {
            task.share_constants(first);
        }
        tasks.push(task);
    }
    let mut s = Shard {
        index: tasks.iter().enumerate().map(|(i, t)| (t.subject, i)).collect(),
        served: spec.served.iter().copied().collect(),
        last_frame_ns: vec![0; tasks.len()],
        live: vec![false; tasks.len()],
        attached: vec![false; tasks.len()],
        unknown: ahash::AHashSet::with_capacity(UNKNOWN_SUBJECTS_REPORTED),
        report_unknown: worker == 0,
        data: Data::new(model),
        tasks,
    };
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| setup(IpcSetupError::WaitSet(e).into()))?;
    let attach = |l| {
        waitset
            .attach_notification(l)
            .map_err(|e| setup(IpcSetupError::Attach(e).into()))
    };
    let guards = [
        attach(&imu.listener)?,
        attach(&hand_load.listener)?,
        attach(&control.listener)?,
    ];
    let tick = waitset
        .attach_interval(LOST_CHECK)
        .map_err(|e| setup(IpcSetupError::Attach(e).into()))?;
    tracing::info!(gateway, worker, subjects = shard.len(), "worker serving");
    let mut failure = None;
    let mut on_wake = |id: WaitSetAttachmentId<ipc::Service>| {
        if stop.load(Ordering::Relaxed) {
            return CallbackProgression::Stop;
        }
        let woke = if id.has_event_from(&tick) {
            Woke::Tick
        } else if id.has_event_from(&guards[1]) {
            Woke::HandLoad
        } else if id.has_event_from(&guards[2]) {
            Woke::Control
        } else {
            Woke::Imu
        };
        match wake(
            model, &imu, &hand_load, &control, &mut s, &mut out, woke, &node, &setup,
        ) {
            Ok(()) => CallbackProgression::Continue,
            Err(e) => {
                failure = Some(e);
                CallbackProgression::Stop
            }
        }
    };
    let result = loop {
        match waitset.wait_and_process(&mut on_wake) {
            Ok(WaitSetRunResult::Interrupt) if !stop.load(Ordering::Relaxed) => continue,
            other => break other,
        }
    };
    if let Some(e) = failure {
        return Err(e);
    }
    if let Err(e) = result {
        return Err(setup(IpcFrameError::Wait(e).into()));
    }
    tracing::info!(gateway, worker, "worker stopped");
    Ok(s.tasks.into_iter().map(|t| t.report).collect())
}

/// What woke a worker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Woke {
    Imu,
    HandLoad,
    Control,
    Tick,
}

/// One wake of a worker: the slices waiting on what woke it (each slice's outputs go
/// out before the next is taken on), or the look for lost sources.
#[allow(clippy::too_many_arguments)]
fn wake(
    model: &Model,
    imu: &GatewaySubscriber<ImuFrame>,
    hand_load: &GatewaySubscriber<HandLoad>,
    control: &GatewaySubscriber<Control>,
    s: &mut Shard,
    out: &mut Batch,
    woke: Woke,
    node: &Node<ipc::Service>,
    ipc: &dyn Fn(IpcError) -> ServiceError,
) -> Result<(), ServiceError> {
    match woke {
        Woke::HandLoad => {
            hand_load.drain_events();
            while let Some(slice) = hand_load.receive().map_err(|e| ipc(e.into()))? {
                for h in slice.values() {
                    if let Some(i) = s.index.get(&h.subject_id) {
                        s.tasks[*i].hand_load(h);
                    }
                }
            }
        }
        Woke::Control => {
            control.drain_events();
            while let Some(slice) = control.receive().map_err(|e| ipc(e.into()))? {
                for c in slice.values() {
                    if let Some(i) = s.index.get(&c.subject_id) {
                        s.tasks[*i].control(c);
                    }
                }
            }
        }
        // The tick reads the IMU stream too: frames whose notification did not reach
        // the worker wait at most one tick.
        Woke::Imu | Woke::Tick => {
            let died = imu.drain_events();
            while let Some(slice) = imu.receive().map_err(|e| ipc(e.into()))? {
                let origin = Some(slice.origin());
                let now_ns = monotonic_ns();
                for frame in slice.values() {
                    let Some(i) = s.task(frame.subject_id) else {
                        continue;
                    };
                    let t = &mut s.tasks[i];
                    if !s.live[i] {
                        s.live[i] = true;
                        t.live();
                    }
                    s.last_frame_ns[i] = now_ns;
                    s.attached[i] = true;
                    t.frame(model, frame, origin, now_ns, &mut s.data, out)
                        .map_err(|e| failed(t.subject, e))?;
                }
                drop(slice);
                out.flush().map_err(|e| ipc(e.into()))?;
            }
            if died {
                s.died(out)?;
            }
            if woke == Woke::Tick {
                s.lost(monotonic_ns(), out)?;
                sweep_dead_nodes(node);
            }
        }
    }
    out.flush().map_err(|e| ipc(e.into()))
}
