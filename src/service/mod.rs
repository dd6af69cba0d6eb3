//! The service: per subject, one blocking task takes the IMU stream in (ingest
//! checks), runs the pipeline and publishes joints, loads, alerts and the cumulative
//! load; it listens to the hand-load and control topics. A tokio runtime supervises the
//! tasks; the caller decides when to stop (a signal, a timer, a test).
//!
//! Each subject's frames come from one source at a time ([`source`]): a second
//! publisher's frames are dropped with a warning naming both, and a new source (a
//! restart, another publisher after the first stopped) gets the calibration in use only
//! provisionally, until its first still N-pose keeps or replaces it
//! ([`SubjectPipeline::new_source`]).

pub mod config;
pub mod source;
pub mod wire;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use ergostream_proto::{
    AlertEvent, Control, CumulativeLoad, HandLoad, ImuFrame, JointFrame, LoadFrame, Topic,
};
use iceoryx2::prelude::CallbackProgression;

pub use config::{ConfigError, InvalidConfig, ServiceConfig, SubjectConfig};
pub use wire::{alert_event, fill_outputs};

use crate::clock::monotonic_ns;
use crate::describe::describe_alert;
use crate::dynamics::RneaError;
use crate::ingest::{run_stream, FrameCheck, StreamEvent};
use crate::ipc::{IpcError, IpcSettings, Origin, StreamPublisher, StreamSubscriber};
use crate::model::Model;
use crate::pipeline::calibrate::{LayoutSource, SourceDecision};
use crate::pipeline::monitor::Phase;
use crate::pipeline::{Outcome, PipelineConfig, PipelineError, SubjectPipeline};
use source::{NewSource, SourceTracker, SourceVerdict};

/// What one subject's task saw, reported at exit.
#[derive(Debug, Default, Clone, Copy)]
pub struct SubjectReport {
    pub subject: u32,
    pub received: u64,
    pub rejected: u64,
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
}

/// An origin for the log.
fn source_name(origin: Option<Origin>) -> String {
    origin.map_or_else(|| "a publisher of unknown identity".into(), |o| o.to_string())
}

/// Publishes and logs the alert events of the pipeline's last step.
fn publish_alerts(
    pipeline: &SubjectPipeline,
    publisher: &StreamPublisher<AlertEvent>,
    subject: u32,
    report: &mut SubjectReport,
) -> Result<(), crate::ipc::IpcError> {
    for a in pipeline.alerts() {
        let ev = alert_event(subject, a);
        report.alerts += 1;
        if a.phase == Phase::Start {
            tracing::warn!("{}", describe_alert(&ev));
        } else {
            tracing::info!("{}", describe_alert(&ev));
        }
        publisher.send(&ev)?;
    }
    Ok(())
}

/// Why one subject's task stopped.
#[derive(Debug, thiserror::Error)]
pub enum SubjectError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("setting up the pipeline")]
    Pipeline(#[from] PipelineError),
    #[error("setting up the pipeline")]
    Wire(#[from] wire::WireError),
    #[error("Newton-Euler")]
    Dynamics(#[from] RneaError),
}

/// Why the service stopped other than by request.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error("configuration")]
    Config(#[from] InvalidConfig),
    #[error("subject {subject}")]
    Subject {
        subject: u32,
        #[source]
        source: SubjectError,
    },
    #[error("subject task failed")]
    Task(#[from] tokio::task::JoinError),
}

/// Serves one subject until `stop` turns true.
pub fn serve_subject(
    settings: &IpcSettings,
    model: &Model,
    config: PipelineConfig,
    cumulative_period_s: f64,
    subject: u32,
    stop: &AtomicBool,
) -> Result<SubjectReport, SubjectError> {
    let node = settings.node(&format!("ergostream-run-{}-{subject}", std::process::id()))?;
    let imu = StreamSubscriber::<ImuFrame>::new(&node, Topic::Imu, subject)?;
    let hand_load = StreamSubscriber::<HandLoad>::new(&node, Topic::HandLoad, subject)?;
    let control = StreamSubscriber::<Control>::new(&node, Topic::Control, subject)?;
    let joints_pub = StreamPublisher::<JointFrame>::new(&node, Topic::Joints, subject)?;
    let loads_pub = StreamPublisher::<LoadFrame>::new(&node, Topic::Loads, subject)?;
    let alerts_pub = StreamPublisher::<AlertEvent>::new(&node, Topic::Alerts, subject)?;
    let cumulative_pub = StreamPublisher::<CumulativeLoad>::new(&node, Topic::Cumulative, subject)?;
    let mut pipeline = SubjectPipeline::new(model, config)?;
    wire::check_model(model)?;
    let mut check = FrameCheck::default();
    let mut joints = JointFrame::default();
    let mut loads = LoadFrame::default();
    let mut report = SubjectReport {
        subject,
        ..Default::default()
    };
    let period_ns = (cumulative_period_s * 1e9) as u64;
    let mut next_cumulative_ns = 0u64;
    let mut waiting_logged = false;
    let mut missing_logged = None;
    let mut sources = SourceTracker::default();
    let layout = match config.layout {
        LayoutSource::Declared(l) => l.to_string(),
        LayoutSource::Detect => "detected from the first still window".into(),
    };
    tracing::info!(
        subject,
        filter = config.filter.name,
        layout,
        "serving; waiting for a still N-pose to calibrate"
    );
    let log_assumed = |pipeline: &SubjectPipeline| {
        let assumed = pipeline.assumed_joints(model);
        if !assumed.is_empty() {
            tracing::warn!(
                subject,
                layout = %pipeline.kinematics.layout(),
                "assumed joints (no sensor; held at the N-pose, outputs flagged ASSUMED_JOINTS): {}",
                assumed.join(", ")
            );
        }
    };
    let end = run_stream(&node, &imu, Some(stop), |event| -> Result<_, SubjectError> {
        let frame = match event {
            StreamEvent::Frame(f) | StreamEvent::History(f) => f,
            StreamEvent::Live => {
                tracing::info!(subject, "IMU source live");
                return Ok(CallbackProgression::Continue);
            }
            StreamEvent::Lost | StreamEvent::Died => {
                sources.gone();
                if matches!(event, StreamEvent::Died) {
                    tracing::warn!(subject, "IMU source died");
                    check.source_reset();
                } else {
                    tracing::warn!(subject, "IMU source lost (no frame for 250 ms)");
                }
                pipeline.source_reset();
                publish_alerts(&pipeline, &alerts_pub, subject, &mut report)?;
                return Ok(CallbackProgression::Continue);
            }
        };
        report.received += 1;
        // Side channels first: their messages are stamped in sensor time.
        while let Ok(Some(h)) = hand_load.receive() {
            if h.kg.is_finite() && h.kg >= 0.0 {
                pipeline.set_hand_load(h.timestamp_ns, h.kg);
            } else {
                tracing::warn!(subject, kg = h.kg, "hand load ignored: not a non-negative mass");
            }
        }
        while let Ok(Some(c)) = control.receive() {
            if c.command == Control::CALIBRATE {
                tracing::info!(subject, "calibration requested: hold the N-pose");
                pipeline.request_calibration();
            } else {
                tracing::warn!(subject, command = c.command, "unknown control command ignored");
            }
        }
        let origin = imu.last_origin();
        match sources.observe(origin, frame.sequence, monotonic_ns()) {
            SourceVerdict::Same => {}
            SourceVerdict::New(why) => {
                report.sources += 1;
                let why = match why {
                    NewSource::First => "first frames",
                    NewSource::Publisher { .. } => "another publisher",
                    NewSource::SequenceRestart => "sequence restarted",
                };
                let source = source_name(origin);
                if pipeline.calibration.is_some() {
                    tracing::warn!(
                        subject,
                        "new IMU source {source} ({why}): the calibration in use is unverified until its first still N-pose; outputs flagged meanwhile"
                    );
                } else {
                    tracing::info!(subject, "IMU source {source} ({why})");
                }
                check.source_reset();
                pipeline.new_source();
                publish_alerts(&pipeline, &alerts_pub, subject, &mut report)?;
            }
            SourceVerdict::Second {
                current,
                other,
                first,
            } => {
                report.second_publisher_frames += 1;
                if first {
                    report.second_publishers += 1;
                    tracing::warn!(
                        "subject {subject}: second publisher on the IMU service: {} while {} is live; keeping the latter, dropping the other's frames",
                        source_name(other),
                        source_name(current)
                    );
                }
                return Ok(CallbackProgression::Continue);
            }
        }
        if let Err(reason) = check.check(frame) {
            report.rejected += 1;
            if report.rejected <= 5 || report.rejected.is_multiple_of(100) {
                tracing::warn!(subject, sequence = frame.sequence, "frame skipped: {reason}");
            }
            return Ok(CallbackProgression::Continue);
        }
        let outcome = pipeline.process(model, frame)?;
        if pipeline.missing_sensor() != missing_logged {
            missing_logged = pipeline.missing_sensor();
            if let Some(m) = missing_logged {
                tracing::error!(
                    subject,
                    "calibration: {m}; waiting (check the sensor, or the subject's layout in the configuration)"
                );
            }
        }
        match outcome {
            Outcome::WaitingForNPose(..) => {
                if !waiting_logged {
                    tracing::info!(subject, "not calibrated yet: waiting for a still N-pose");
                    waiting_logged = true;
                }
            }
            Outcome::Calibrated { heading_rad } => {
                report.calibrations += 1;
                tracing::info!(
                    subject,
                    heading_deg = heading_rad.to_degrees(),
                    "calibrated from the N-pose"
                );
                log_assumed(&pipeline);
            }
            outcome => {
                match outcome {
                    Outcome::Recalibrated { heading_rad } => {
                        report.calibrations += 1;
                        tracing::info!(
                            subject,
                            heading_deg = heading_rad.to_degrees(),
                            "calibrated again"
                        );
                        log_assumed(&pipeline);
                    }
                    Outcome::RecalibrationRefused { max_angle_rad } => tracing::warn!(
                        subject,
                        max_angle_deg = max_angle_rad.to_degrees(),
                        "still, but not in the N-pose: calibration keeps waiting"
                    ),
                    Outcome::SourceChecked(c) => {
                        let (angle_deg, mount_deg, sensor) = (
                            c.max_angle_rad.to_degrees(),
                            c.max_mount_change_rad.to_degrees(),
                            c.sensor.name(),
                        );
                        match c.decision {
                            SourceDecision::Kept => {
                                report.calibrations_verified += 1;
                                tracing::info!(
                                    subject,
                                    max_angle_deg = angle_deg,
                                    max_mount_change_deg = mount_deg,
                                    sensor,
                                    "calibration verified by the new source's N-pose: kept"
                                );
                            }
                            SourceDecision::Replaced { heading_rad } => {
                                report.calibrations += 1;
                                report.calibrations_replaced += 1;
                                tracing::warn!(
                                    subject,
                                    max_angle_deg = angle_deg,
                                    max_mount_change_deg = mount_deg,
                                    sensor,
                                    heading_deg = heading_rad.to_degrees(),
                                    "calibration replaced: the new source's sensors sit differently on the body (another suit, or strapped anew)"
                                );
                                log_assumed(&pipeline);
                            }
                            SourceDecision::NotNPose => tracing::warn!(
                                subject,
                                max_angle_deg = angle_deg,
                                "new source still, but not in the N-pose under the inherited calibration: it stays unverified"
                            ),
                        }
                    }
                    _ => {}
                }
                if pipeline.calibration_unverified() {
                    report.unverified_outputs += 1;
                }
                fill_outputs(model, &pipeline, frame, &mut joints, &mut loads);
                joints_pub.send(&joints)?;
                loads_pub.send(&loads)?;
                report.outputs += 1;
                publish_alerts(&pipeline, &alerts_pub, subject, &mut report)?;
                if pipeline.estimate_time_ns >= next_cumulative_ns {
                    next_cumulative_ns = pipeline.estimate_time_ns.saturating_add(period_ns);
                    let c = pipeline.monitor.cumulative;
                    let msg = CumulativeLoad {
                        timestamp_ns: pipeline.estimate_time_ns,
                        frames: c.frames,
                        lifts: c.lifts,
                        subject_id: subject,
                        reserved: 0,
                        extension_impulse_nms: c.extension_impulse_nms,
                        seconds_above_warning: c.seconds_above_warning,
                        peak_compression_n: c.peak_compression_n,
                        peak_extension_nm: c.peak_extension_nm,
                    };
                    cumulative_pub.send(&msg)?;
                }
            }
        }
        Ok(CallbackProgression::Continue)
    })?;
    tracing::info!(subject, ?end, "stopped");
    Ok(report)
}

/// Starts one blocking task per subject and waits for them. `shutdown` resolving (a
/// signal, a timer, a test's request) sets `stop`, and so does one subject failing: the
/// others stop at once and the first failure is returned.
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
    for &subject in &config.subjects {
        let pipeline = PipelineConfig {
            filter,
            root,
            limits: config.limits_for(subject),
            layout: config.layout_for(subject),
            headings,
            ..PipelineConfig::default()
        };
        let (settings, model, stop) = (settings.clone(), model.clone(), stop.clone());
        let period = config.cumulative_period_s;
        tasks.spawn_blocking(move || {
            serve_subject(&settings, &model, pipeline, period, subject, &stop)
                .map_err(|source| ServiceError::Subject { subject, source })
        });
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
                reports.push(r);
                None
            }
            Ok(Err(e)) => Some(e),
            Err(e) => Some(ServiceError::Task(e)),
        };
        if let Some(e) = failed {
            tracing::error!(
                "{}; stopping the other subjects",
                crate::describe::error_chain(&e)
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
