//! One subject's work in the service, whichever way its frames come (its own topics, or
//! a gateway's): ingest checks, the source in use, the pipeline, and the outputs handed
//! to an [`Outputs`] sink. No allocation per frame.

use ergostream_proto::{
    AlertEvent, Control, CumulativeLoad, HandLoad, ImuFrame, JointFrame, LiftEvent, LoadFrame, ScoreFrame,
};

use super::messages::{alert_event, fill_outputs, lift_event, score_frame};
use super::source::{NewSource, SourceTracker, SourceVerdict};
use super::{SubjectReport, SubjectTaskError};
use crate::dynamics::Data;
use crate::ingest::FrameCheck;
use crate::ipc::{IpcFrameError, Origin};
use crate::model::Model;
use crate::pipeline::calibrate::{LayoutSource, MissingSensor, SourceCheck, SourceDecision};
use crate::pipeline::monitor::Phase;
use crate::pipeline::recording_run::Reason;
use crate::pipeline::{Outcome, PipelineConfig, SubjectPipeline};
use crate::service::describe::{describe_alert, describe_lift};

/// Where a subject's outputs go. The sink holds the joints and loads frames an output is
/// written into (one pair for all the subjects it serves, so a subject's output is not
/// first written into memory of its own).
pub trait Outputs {
    /// The frames the next joints and loads are written into.
    fn frames(&mut self) -> (&mut JointFrame, &mut LoadFrame);
    /// Publishes the joints and loads written into [`Self::frames`].
    fn publish_frames(&mut self) -> Result<(), IpcFrameError>;
    fn alert(&mut self, alert: &AlertEvent) -> Result<(), IpcFrameError>;
    fn cumulative(&mut self, cumulative: &CumulativeLoad) -> Result<(), IpcFrameError>;
    fn scores(&mut self, scores: &ScoreFrame) -> Result<(), IpcFrameError>;
    fn lift(&mut self, lift: &LiftEvent) -> Result<(), IpcFrameError>;
}

/// An origin for the log.
fn source_name(origin: Option<Origin>) -> String {
    origin.map_or_else(|| "a publisher of unknown identity".into(), |o| o.to_string())
}

/// How a subject's stream stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gone {
    /// No frame for [`crate::ipc::SOURCE_LOST_AFTER`].
    Lost,
    /// The publisher's process died.
    Died,
}

/// One subject's state in the service.
pub struct SubjectTask {
    pub subject: u32,
    pub report: SubjectReport,
    pipeline: SubjectPipeline,
    check: FrameCheck,
    sources: SourceTracker,
    cumulative_period_ns: u64,
    next_cumulative_ns: u64,
    waiting_logged: bool,
    missing_logged: Option<MissingSensor>,
    /// The source in use, once a frame of it was taken.
    pub source: Option<Option<Origin>>,
}

impl SubjectTask {
    /// See [`SubjectPipeline::share_constants`].
    pub fn share_constants(&mut self, other: &SubjectTask) {
        self.pipeline.share_constants(&other.pipeline);
    }

    pub fn new(
        model: &Model,
        config: PipelineConfig,
        cumulative_period_s: f64,
        subject: u32,
    ) -> Result<Self, SubjectTaskError> {
        let pipeline = SubjectPipeline::new(model, config)?;
        super::messages::check_model(model)?;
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
        Ok(SubjectTask {
            subject,
            report: SubjectReport {
                subject,
                ..Default::default()
            },
            pipeline,
            check: FrameCheck::default(),
            sources: SourceTracker::default(),
            cumulative_period_ns: (cumulative_period_s * 1e9) as u64,
            next_cumulative_ns: 0,
            waiting_logged: false,
            missing_logged: None,
            source: None,
        })
    }

    /// Frames arrive (again, or for the first time).
    pub fn live(&self) {
        tracing::info!(subject = self.subject, "IMU source live");
    }

    /// The stream was lost or its publisher died.
    pub fn gone(&mut self, how: Gone, out: &mut impl Outputs) -> Result<(), SubjectTaskError> {
        let subject = self.subject;
        self.sources.gone();
        match how {
            Gone::Died => {
                tracing::warn!(subject, "IMU source died");
                self.check.source_reset();
            }
            Gone::Lost => tracing::warn!(subject, "IMU source lost (no frame for 250 ms)"),
        }
        self.pipeline.source_reset();
        self.publish_alerts(out)
    }

    /// A hand-load message (sensor time).
    pub fn hand_load(&mut self, h: &HandLoad) {
        match ergostream_proto::plausible::check_hand_load(h.kg) {
            Ok(()) => self.pipeline.set_hand_load(h.timestamp_ns, h.kg),
            Err(e) => {
                self.report.hand_loads_refused += 1;
                if self.report.hand_loads_refused <= 5 || self.report.hand_loads_refused.is_multiple_of(100) {
                    tracing::warn!(subject = self.subject, "hand load refused: {e}");
                }
            }
        }
    }

    /// A control message.
    pub fn control(&mut self, c: &Control) {
        if c.command == Control::CALIBRATE {
            tracing::info!(subject = self.subject, "calibration requested: hold the N-pose");
            self.pipeline.request_calibration();
        } else {
            tracing::warn!(
                subject = self.subject,
                command = c.command,
                "unknown control command ignored"
            );
        }
    }

    fn publish_alerts(&mut self, out: &mut impl Outputs) -> Result<(), SubjectTaskError> {
        for a in self.pipeline.alerts() {
            let ev = alert_event(self.subject, a);
            self.report.alerts += 1;
            if a.phase == Phase::Start {
                tracing::warn!(target: crate::service::describe::ALERT_LOG_TARGET, "{}", describe_alert(&ev));
            } else {
                tracing::info!(target: crate::service::describe::ALERT_LOG_TARGET, "{}", describe_alert(&ev));
            }
            out.alert(&ev)?;
        }
        Ok(())
    }

    fn log_assumed(&self, model: &Model) {
        let assumed = self.pipeline.assumed_joints(model);
        if !assumed.is_empty() {
            tracing::warn!(
                subject = self.subject,
                layout = %self.pipeline.kinematics.layout(),
                "assumed joints (no sensor; held at the N-pose, outputs flagged ASSUMED_JOINTS): {}",
                assumed.join(", ")
            );
        }
    }

    /// One IMU frame from `origin`, received at `now_ns` (CLOCK_MONOTONIC); `data`
    /// holds the Newton–Euler pass of its output (see [`SubjectPipeline::process`]).
    pub fn frame(
        &mut self,
        model: &Model,
        frame: &ImuFrame,
        origin: Option<Origin>,
        now_ns: u64,
        data: &mut Data,
        out: &mut impl Outputs,
    ) -> Result<(), SubjectTaskError> {
        let subject = self.subject;
        self.report.received += 1;
        match self.sources.observe(origin, frame.sequence, now_ns) {
            SourceVerdict::Same => {}
            SourceVerdict::New(why) => {
                self.report.sources += 1;
                self.source = Some(origin);
                let why = match why {
                    NewSource::First => "first frames",
                    NewSource::Publisher { .. } => "another publisher",
                    NewSource::SequenceRestart => "sequence restarted",
                };
                let source = source_name(origin);
                if self.pipeline.calibration.is_some() {
                    tracing::warn!(
                        subject,
                        "new IMU source {source} ({why}): the calibration in use is unverified until its first still N-pose; outputs flagged meanwhile"
                    );
                } else {
                    tracing::info!(subject, "IMU source {source} ({why})");
                }
                self.check.source_reset();
                self.pipeline.new_source();
                self.publish_alerts(out)?;
            }
            SourceVerdict::Second {
                current,
                other,
                first,
            } => {
                self.report.second_publisher_frames += 1;
                if first {
                    self.report.second_publishers += 1;
                    tracing::warn!(
                        "subject {subject}: second publisher on the IMU service: {} while {} is live; keeping the latter, dropping the other's frames",
                        source_name(other),
                        source_name(current)
                    );
                }
                return Ok(());
            }
        }
        let lost_before = self.check.counts.lost;
        if let Err(reason) = self.check.check(frame) {
            self.report.rejected += 1;
            self.report.rejected_by[Reason::of(&reason) as usize] += 1;
            if self.report.rejected <= 5 || self.report.rejected.is_multiple_of(100) {
                tracing::warn!(subject, sequence = frame.sequence, "frame skipped: {reason}");
            }
            return Ok(());
        }
        let lost = self.check.counts.lost - lost_before;
        if lost > 0 {
            self.report.lost += lost;
            self.report.gaps += 1;
            if self.report.gaps <= 5 || self.report.gaps.is_multiple_of(100) {
                tracing::warn!(
                    subject,
                    sequence = frame.sequence,
                    "{lost} frames lost before this one (a gap in the stream: the source dropped them or this service fell behind and its buffer overflowed); {} lost in {} gaps so far",
                    self.report.lost,
                    self.report.gaps
                );
            }
        }
        let outcome = self.pipeline.process(model, frame, data)?;
        if self.pipeline.missing_sensor() != self.missing_logged {
            self.missing_logged = self.pipeline.missing_sensor();
            if let Some(m) = self.missing_logged {
                tracing::error!(
                    subject,
                    "calibration: {m}; waiting (check the sensor, or the subject's layout in the configuration)"
                );
            }
        }
        match outcome {
            Outcome::WaitingForNPose(..) => {
                if !self.waiting_logged {
                    tracing::info!(subject, "not calibrated yet: waiting for a still N-pose");
                    self.waiting_logged = true;
                }
                return Ok(());
            }
            Outcome::Calibrated { heading_rad } => {
                self.report.calibrations += 1;
                tracing::info!(
                    subject,
                    heading_deg = heading_rad.to_degrees(),
                    "calibrated from the N-pose"
                );
                self.log_assumed(model);
                return Ok(());
            }
            Outcome::Recalibrated { heading_rad } => {
                self.report.calibrations += 1;
                tracing::info!(
                    subject,
                    heading_deg = heading_rad.to_degrees(),
                    "calibrated again"
                );
                self.log_assumed(model);
            }
            Outcome::RecalibrationRefused { max_angle_rad } => tracing::warn!(
                subject,
                max_angle_deg = max_angle_rad.to_degrees(),
                "still, but not in the N-pose: calibration keeps waiting"
            ),
            Outcome::SourceChecked(c) => self.source_checked(model, c),
            _ => {}
        }
        if self.pipeline.calibration_unverified() {
            self.report.unverified_outputs += 1;
        }
        let (joints, loads) = out.frames();
        fill_outputs(model, &self.pipeline, data, frame, joints, loads);
        out.publish_frames()?;
        self.report.outputs += 1;
        let ergonomics = &self.pipeline.ergonomics;
        if let Some(l) = &ergonomics.lift_score {
            self.report.lifts += 1;
            let ev = lift_event(subject, l);
            tracing::info!("{}", describe_lift(&ev));
            out.lift(&ev)?;
        }
        if let Some(s) = &ergonomics.sample {
            out.scores(&score_frame(subject, self.pipeline.flags, s))?;
        }
        self.publish_alerts(out)?;
        if self.pipeline.estimate_time_ns >= self.next_cumulative_ns {
            self.next_cumulative_ns = self
                .pipeline
                .estimate_time_ns
                .saturating_add(self.cumulative_period_ns);
            let c = self.pipeline.monitor.cumulative;
            out.cumulative(&CumulativeLoad {
                timestamp_ns: self.pipeline.estimate_time_ns,
                frames: c.frames,
                lifts: c.lifts,
                subject_id: subject,
                reserved: 0,
                extension_impulse_nms: c.extension_impulse_nms,
                seconds_above_warning: c.seconds_above_warning,
                peak_compression_n: c.peak_compression_n,
                peak_extension_nm: c.peak_extension_nm,
            })?;
        }
        Ok(())
    }

    fn source_checked(&mut self, model: &Model, c: SourceCheck) {
        let subject = self.subject;
        let (angle_deg, mount_deg, sensor) = (
            c.max_angle_rad.to_degrees(),
            c.max_mount_change_rad.to_degrees(),
            c.sensor.name(),
        );
        match c.decision {
            SourceDecision::Kept => {
                self.report.calibrations_verified += 1;
                tracing::info!(
                    subject,
                    max_angle_deg = angle_deg,
                    max_mount_change_deg = mount_deg,
                    sensor,
                    "calibration verified by the new source's N-pose: kept"
                );
            }
            SourceDecision::Replaced { heading_rad } => {
                self.report.calibrations += 1;
                self.report.calibrations_replaced += 1;
                tracing::warn!(
                    subject,
                    max_angle_deg = angle_deg,
                    max_mount_change_deg = mount_deg,
                    sensor,
                    heading_deg = heading_rad.to_degrees(),
                    "calibration replaced: the new source's sensors sit differently on the body (another suit, or strapped anew)"
                );
                self.log_assumed(model);
            }
            SourceDecision::NotNPose => tracing::warn!(
                subject,
                max_angle_deg = angle_deg,
                "new source still, but not in the N-pose under the inherited calibration: it stays unverified"
            ),
        }
    }
}
