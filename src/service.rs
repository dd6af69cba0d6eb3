//! `ergostream run`: the service. Per subject, one blocking task takes the IMU stream
//! in (ingest checks), runs the pipeline and publishes joints, loads, alerts and the
//! cumulative load; it listens to the hand-load and control topics. A tokio runtime
//! supervises the tasks and turns SIGINT/SIGTERM into a stop flag.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use clap::Args;
use ergostream_proto::{
    AlertEvent, Control, CumulativeLoad, HandLoad, ImuFrame, JointFrame, LoadFrame, Topic, N_FRAMES,
};
use iceoryx2::prelude::CallbackProgression;
use serde::Deserialize;

use crate::cli::{BodyArgs, IpcArgs};
use crate::ingest::{run_stream, FrameCheck, StreamEvent};
use crate::ipc::{IpcSettings, StreamPublisher, StreamSubscriber};
use crate::model::Model;
use crate::pipeline::monitor::{Alert, Limits, Phase, Quantity};
use crate::pipeline::{filter_choice, Outcome, PipelineConfig, SubjectPipeline, DEFAULT_FILTER, FILTERS};

#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// Service configuration (TOML; see deploy/ergostream.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Subject id to serve; repeat for several (overrides the configuration's list).
    #[arg(long = "subject-id", value_name = "ID")]
    pub subjects: Vec<u32>,
    /// Filter: paper, butterworth-fast or sg-gyro (overrides the configuration).
    #[arg(long)]
    pub filter: Option<String>,
    #[command(flatten)]
    pub ipc: IpcArgs,
    #[command(flatten)]
    pub body: BodyArgs,
}

/// The service configuration file.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServiceConfig {
    pub subjects: Vec<u32>,
    pub filter: String,
    /// Cumulative load is published this often, s (sensor time).
    pub cumulative_period_s: f64,
    /// Limits for every subject...
    pub limits: Limits,
    /// ...unless a subject has its own: `[subject.<id>] limits = { ... }`.
    pub subject: std::collections::BTreeMap<String, SubjectConfig>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubjectConfig {
    pub limits: Limits,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            subjects: vec![1],
            filter: DEFAULT_FILTER.into(),
            cumulative_period_s: 1.0,
            limits: Limits::default(),
            subject: Default::default(),
        }
    }
}

impl ServiceConfig {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let config: ServiceConfig =
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        config.validate().with_context(|| path.display().to_string())?;
        Ok(config)
    }

    fn validate(&self) -> Result<()> {
        if filter_choice(&self.filter).is_none() {
            let names: Vec<&str> = FILTERS.iter().map(|f| f.name).collect();
            bail!("filter: unknown `{}` (known: {})", self.filter, names.join(", "));
        }
        if !(self.cumulative_period_s > 0.0 && self.cumulative_period_s.is_finite()) {
            bail!("cumulative_period_s: must be a positive number of seconds");
        }
        self.limits.validate().context("limits")?;
        for (id, s) in &self.subject {
            id.parse::<u32>()
                .map_err(|_| anyhow::anyhow!("subject.{id}: subject ids are numbers"))?;
            s.limits
                .validate()
                .with_context(|| format!("subject.{id}.limits"))?;
        }
        Ok(())
    }

    pub fn limits_for(&self, subject: u32) -> Limits {
        self.subject
            .get(&subject.to_string())
            .map_or(self.limits, |s| s.limits)
    }
}

/// What one subject's task saw, reported at exit.
#[derive(Debug, Default, Clone, Copy)]
pub struct SubjectReport {
    pub subject: u32,
    pub received: u64,
    pub rejected: u64,
    pub outputs: u64,
    pub alerts: u64,
    pub calibrations: u64,
}

/// One-line description of an alert event (console and log).
pub fn describe_alert(a: &AlertEvent) -> String {
    let quantity = Quantity::ALL
        .get(a.quantity as usize)
        .map_or("unknown", |q| q.name());
    let unit = if a.quantity == Quantity::Compression as u32 {
        "N"
    } else {
        "N m"
    };
    let severity = if a.severity == 2 { "CRITICAL" } else { "warning" };
    if a.phase == 1 {
        format!(
            "subject {}: {severity} L5/S1 {quantity} above {:.0} {unit} since {:.3} s (peak {:.0} {unit})",
            a.subject_id,
            a.level,
            a.start_ns as f64 * 1e-9,
            a.peak
        )
    } else {
        format!(
            "subject {}: {severity} L5/S1 {quantity} ended after {:.2} s (peak {:.0} {unit}, impulse {:.0} {unit} s)",
            a.subject_id, a.duration_s, a.peak, a.impulse
        )
    }
}

/// One-line summary of a loads frame: time, hand load, L5/S1 moments, compression.
pub fn describe_loads(f: &LoadFrame) -> String {
    format!(
        "t {:10.3} s  load {:4.1} kg  L5/S1 extension {:+7.1}  lateral {:+6.1}  twist {:+6.1} N m  compression {:5.0} N",
        f.estimate_time_ns as f64 * 1e-9,
        f.hand_load_kg,
        f.named[0],
        f.named[1],
        f.named[2],
        f.l5s1_compression_n
    )
}

/// The wire form of an alert.
pub fn alert_event(subject: u32, a: &Alert) -> AlertEvent {
    AlertEvent {
        sequence: a.sequence,
        start_ns: a.start_ns,
        end_ns: a.end_ns,
        subject_id: subject,
        phase: if a.phase == Phase::Start { 1 } else { 2 },
        quantity: a.quantity as u32,
        severity: a.severity as u32,
        level: a.level,
        peak: a.peak,
        impulse: a.impulse,
        duration_s: if a.phase == Phase::End {
            a.end_ns.saturating_sub(a.start_ns) as f64 * 1e-9
        } else {
            0.0
        },
    }
}

/// Copies the pipeline's last output into the wire frames (no allocation).
pub fn fill_outputs(p: &SubjectPipeline, frame: &ImuFrame, joints: &mut JointFrame, loads: &mut LoadFrame) {
    joints.sequence = frame.sequence;
    joints.timestamp_ns = frame.timestamp_ns;
    joints.estimate_time_ns = p.estimate_time_ns;
    joints.delay_ns = p.delay_ns;
    joints.subject_id = frame.subject_id;
    joints.flags = p.flags;
    joints.q.copy_from_slice(&p.state.q);
    joints.qd.copy_from_slice(&p.state.qd);
    joints.qdd.copy_from_slice(&p.state.qdd);
    for (r, s) in joints.residual_rad.iter_mut().zip(&p.kinematics.solver.residual) {
        *r = *s;
    }
    joints.base_acc_frame0 = p.state.base.linear_acc_in_frame0.into();
    joints.base_angular_vel_frame0 = p.state.base.angular_vel_in_frame0.into();
    joints.base_angular_acc_frame0 = p.state.base.angular_acc_in_frame0.into();
    loads.sequence = frame.sequence;
    loads.timestamp_ns = frame.timestamp_ns;
    loads.estimate_time_ns = p.estimate_time_ns;
    loads.delay_ns = p.delay_ns;
    loads.subject_id = frame.subject_id;
    loads.flags = p.flags;
    loads.hand_load_kg = p.state.hand_load_kg;
    loads.l5s1_compression_n = p.compression_n;
    loads.named.copy_from_slice(&p.data.named);
    loads.tau.copy_from_slice(&p.data.tau);
    for i in 0..N_FRAMES.min(p.data.force.len()) {
        loads.force_frame[i] = p.data.force[i].into();
        loads.moment_frame[i] = p.data.moment[i].into();
    }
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

/// Serves one subject until `stop` turns true.
pub fn serve_subject(
    settings: &IpcSettings,
    model: &Model,
    config: PipelineConfig,
    cumulative_period_s: f64,
    subject: u32,
    stop: &AtomicBool,
) -> Result<SubjectReport> {
    let node = settings.node(&format!("ergostream-run-{}-{subject}", std::process::id()))?;
    let imu = StreamSubscriber::<ImuFrame>::new(&node, Topic::Imu, subject)?;
    let hand_load = StreamSubscriber::<HandLoad>::new(&node, Topic::HandLoad, subject)?;
    let control = StreamSubscriber::<Control>::new(&node, Topic::Control, subject)?;
    let joints_pub = StreamPublisher::<JointFrame>::new(&node, Topic::Joints, subject)?;
    let loads_pub = StreamPublisher::<LoadFrame>::new(&node, Topic::Loads, subject)?;
    let alerts_pub = StreamPublisher::<AlertEvent>::new(&node, Topic::Alerts, subject)?;
    let cumulative_pub = StreamPublisher::<CumulativeLoad>::new(&node, Topic::Cumulative, subject)?;
    let mut pipeline = SubjectPipeline::new(model, config)?;
    let mut check = FrameCheck::default();
    let mut joints = JointFrame::default();
    let mut loads = LoadFrame::default();
    let mut report = SubjectReport {
        subject,
        ..Default::default()
    };
    let period_ns = (cumulative_period_s * 1e9) as u64;
    let mut next_cumulative_ns = 0u64;
    let mut failure: Option<anyhow::Error> = None;
    let mut waiting_logged = false;
    tracing::info!(
        subject,
        filter = config.filter.name,
        "serving; waiting for a still N-pose to calibrate"
    );
    let end = run_stream(&node, &imu, Some(stop), |event| {
        let frame = match event {
            StreamEvent::Frame(f) | StreamEvent::History(f) => f,
            StreamEvent::Live => {
                tracing::info!(subject, "IMU source live");
                return CallbackProgression::Continue;
            }
            StreamEvent::Lost | StreamEvent::Died => {
                if matches!(event, StreamEvent::Died) {
                    tracing::warn!(subject, "IMU source died");
                    check.source_reset();
                } else {
                    tracing::warn!(subject, "IMU source lost (no frame for 250 ms)");
                }
                pipeline.source_reset();
                if let Err(e) = publish_alerts(&pipeline, &alerts_pub, subject, &mut report) {
                    failure = Some(e.into());
                    return CallbackProgression::Stop;
                }
                return CallbackProgression::Continue;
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
        if frame.sequence == 0 {
            check.source_reset();
            pipeline.source_reset();
            if let Err(e) = publish_alerts(&pipeline, &alerts_pub, subject, &mut report) {
                failure = Some(e.into());
                return CallbackProgression::Stop;
            }
        }
        if let Err(reason) = check.check(frame) {
            report.rejected += 1;
            if report.rejected <= 5 || report.rejected.is_multiple_of(100) {
                tracing::warn!(subject, sequence = frame.sequence, "frame skipped: {reason}");
            }
            return CallbackProgression::Continue;
        }
        match pipeline.process(model, frame) {
            Err(e) => {
                failure = Some(e.into());
                return CallbackProgression::Stop;
            }
            Ok(Outcome::WaitingForNPose(..)) => {
                if !waiting_logged {
                    tracing::info!(subject, "not calibrated yet: waiting for a still N-pose");
                    waiting_logged = true;
                }
            }
            Ok(Outcome::Calibrated { heading_rad }) => {
                report.calibrations += 1;
                tracing::info!(
                    subject,
                    heading_deg = heading_rad.to_degrees(),
                    "calibrated from the N-pose"
                );
            }
            Ok(outcome) => {
                match outcome {
                    Outcome::Recalibrated { heading_rad } => {
                        report.calibrations += 1;
                        tracing::info!(
                            subject,
                            heading_deg = heading_rad.to_degrees(),
                            "calibrated again"
                        );
                    }
                    Outcome::RecalibrationRefused { max_angle_rad } => tracing::warn!(
                        subject,
                        max_angle_deg = max_angle_rad.to_degrees(),
                        "still, but not in the N-pose: calibration keeps waiting"
                    ),
                    _ => {}
                }
                fill_outputs(&pipeline, frame, &mut joints, &mut loads);
                let sent = joints_pub.send(&joints).and_then(|_| loads_pub.send(&loads));
                if let Err(e) = sent {
                    failure = Some(e.into());
                    return CallbackProgression::Stop;
                }
                report.outputs += 1;
                if let Err(e) = publish_alerts(&pipeline, &alerts_pub, subject, &mut report) {
                    failure = Some(e.into());
                    return CallbackProgression::Stop;
                }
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
                    if let Err(e) = cumulative_pub.send(&msg) {
                        failure = Some(e.into());
                        return CallbackProgression::Stop;
                    }
                }
            }
        }
        CallbackProgression::Continue
    })?;
    if let Some(e) = failure {
        return Err(e.context(format!("subject {subject}")));
    }
    tracing::info!(subject, ?end, "stopped");
    Ok(report)
}

/// Resolved service settings: configuration file, then command line.
pub fn resolve(args: &RunArgs) -> Result<(ServiceConfig, Model)> {
    let mut config = match &args.config {
        Some(path) => ServiceConfig::load(path)?,
        None => ServiceConfig::default(),
    };
    if !args.subjects.is_empty() {
        config.subjects = args.subjects.clone();
    }
    if let Some(f) = &args.filter {
        config.filter = f.clone();
    }
    config.validate()?;
    Ok((config, args.body.build()?))
}

/// Runs the service until SIGINT/SIGTERM or until `stop` turns true.
pub fn run(args: &RunArgs) -> Result<()> {
    let (config, model) = resolve(args)?;
    let mut settings = args.ipc.settings()?;
    settings.handle_signals = false;
    let stop = Arc::new(AtomicBool::new(false));
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    let reports = runtime.block_on(supervise(settings, Arc::new(model), config, stop, None))?;
    for r in reports {
        eprintln!(
            "subject {}: {} frames received, {} skipped, {} outputs, {} calibrations, {} alert events",
            r.subject, r.received, r.rejected, r.outputs, r.calibrations, r.alerts
        );
    }
    Ok(())
}

/// Starts one blocking task per subject and waits for them; SIGINT, SIGTERM or the
/// end of `duration` set `stop`.
pub async fn supervise(
    settings: IpcSettings,
    model: Arc<Model>,
    config: ServiceConfig,
    stop: Arc<AtomicBool>,
    duration: Option<std::time::Duration>,
) -> Result<Vec<SubjectReport>> {
    let filter = filter_choice(&config.filter).context("filter")?;
    let mut tasks = tokio::task::JoinSet::new();
    for &subject in &config.subjects {
        let pipeline = PipelineConfig {
            filter,
            limits: config.limits_for(subject),
            ..PipelineConfig::default()
        };
        let (settings, model, stop) = (settings.clone(), model.clone(), stop.clone());
        let period = config.cumulative_period_s;
        tasks.spawn_blocking(move || serve_subject(&settings, &model, pipeline, period, subject, &stop));
    }
    eprintln!(
        "ergostream run: serving subjects {:?} with filter {} (Ctrl-C to stop)",
        config.subjects, config.filter
    );
    let watcher = tokio::spawn(stop_on_signal(stop.clone(), duration));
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
            Err(e) => Some(anyhow::anyhow!("subject task failed: {e}")),
        };
        if let Some(e) = failed {
            tracing::error!("{e:#}; stopping the other subjects");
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

/// Sets `stop` on SIGINT, SIGTERM or after `duration`.
pub async fn stop_on_signal(stop: Arc<AtomicBool>, duration: Option<std::time::Duration>) {
    let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
        Ok(s) => s,
        Err(e) => {
            tracing::error!("cannot watch SIGTERM: {e}");
            return;
        }
    };
    let sleep = async {
        match duration {
            Some(d) => tokio::time::sleep(d).await,
            None => std::future::pending().await,
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => tracing::info!("SIGINT: stopping"),
        _ = term.recv() => tracing::info!("SIGTERM: stopping"),
        _ = sleep => {}
    }
    stop.store(true, Ordering::Relaxed);
}
