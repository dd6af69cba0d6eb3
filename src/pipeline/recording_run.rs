//! A recording through one of the two assemblies, frame by frame as it is read,
//! in-process, as fast as the machine goes: the live frame checks ([`FrameScreen`]),
//! source restarts and hand-load changes as the live service applies them.
//!
//! Memory does not grow with the recording: [`RecordingRun`] holds the live pipeline's
//! state, or the zero-phase pipeline's current window ([`super::zero_phase_run`]), and the
//! rows and alerts produced since the caller last took them.

use std::collections::VecDeque;
use std::fmt;

use ergostream_proto::{ImuFrame, SensorSite};

use super::monitor::Alert;
use super::row::to_array;
pub use super::row::Row;
use super::zero_phase_run::ZeroPhasePipeline;
use super::{Outcome, PipelineConfig, PipelineError, SubjectPipeline};
use crate::dynamics::{Data, RneaError};
use crate::ingest::{FrameCheck, IngestCounts, Rejection};
use crate::model::Model;

/// Which assembly.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Filtering {
    /// [`SubjectPipeline`] with `config.filter`, frame by frame.
    Live,
    /// [`ZeroPhasePipeline`]: the paper's filter, zero-phase.
    ZeroPhase,
}

/// Why a recording could not be run.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("setting up the pipeline")]
    Setup(#[from] PipelineError),
    #[error("inverse dynamics")]
    Dynamics(#[from] RneaError),
}

/// Why the frame checks rejected a frame, without the particulars.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    NonFinite,
    NotUnit,
    UnknownSensors,
    OutOfRange,
    Duplicate,
    OutOfOrder,
    TimeBackward,
}

impl Reason {
    pub const ALL: [Reason; 7] = [
        Reason::NonFinite,
        Reason::NotUnit,
        Reason::UnknownSensors,
        Reason::OutOfRange,
        Reason::Duplicate,
        Reason::OutOfOrder,
        Reason::TimeBackward,
    ];

    pub fn of(rejection: &Rejection) -> Self {
        match rejection {
            Rejection::NonFinite { .. } => Reason::NonFinite,
            Rejection::NotUnit { .. } => Reason::NotUnit,
            Rejection::UnknownSensors { .. } => Reason::UnknownSensors,
            Rejection::OutOfRange { .. } => Reason::OutOfRange,
            Rejection::Duplicate { .. } => Reason::Duplicate,
            Rejection::OutOfOrder { .. } => Reason::OutOfOrder,
            Rejection::TimeBackward { .. } => Reason::TimeBackward,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Reason::NonFinite => "not finite",
            Reason::NotUnit => "not a unit quaternion",
            Reason::UnknownSensors => "unknown sensor bits",
            Reason::OutOfRange => "beyond the plausibility bounds",
            Reason::Duplicate => "duplicate",
            Reason::OutOfOrder => "out of order",
            Reason::TimeBackward => "time backward",
        }
    }
}

/// A frame the checks rejected.
#[derive(Debug, Clone, PartialEq)]
pub struct Offender {
    /// Place among the recording's IMU frames, from 0.
    pub frame: u64,
    pub sequence: u64,
    /// Sensor time from the recording's first IMU frame, s (negative: before it).
    pub time_s: f64,
    pub rejection: Rejection,
}

impl fmt::Display for Offender {
    /// `frame 12 (sequence 12, 0.12 s): waist: quaternion norm 1.01 is not 1`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "frame {} (sequence {}, {:.2} s): ",
            self.frame, self.sequence, self.time_s
        )?;
        let name = |i: usize| SensorSite::ALL.get(i).map_or("?", |s| s.name());
        match &self.rejection {
            Rejection::NonFinite { sensor, field } => write!(f, "{}: `{field}` is not finite", name(*sensor)),
            Rejection::NotUnit { sensor, norm } => {
                write!(f, "{}: quaternion norm {norm} is not 1", name(*sensor))
            }
            Rejection::OutOfRange {
                sensor,
                field,
                value,
                max,
            } => write!(f, "{}: `{field}` {value:e} is beyond ±{max}", name(*sensor)),
            other => write!(f, "{other}"),
        }
    }
}

/// Offenders a [`FrameScreen`] keeps.
pub const MAX_OFFENDERS: usize = 10;

/// The frame checks of live ingest ([`FrameCheck`]) over a recording's IMU frames in
/// file order, a frame of sequence 0 starting a new stream (a source restart, as
/// `record` writes one): counts per [`Reason`] and the first [`MAX_OFFENDERS`]
/// offenders.
#[derive(Debug, Default, Clone)]
pub struct FrameScreen {
    check: FrameCheck,
    frames: u64,
    first_ns: Option<u64>,
    counts: [u64; Reason::ALL.len()],
    pub offenders: Vec<Offender>,
}

/// Whether a recorded frame starts a new stream (its source restarted).
pub fn starts_stream(frame: &ImuFrame) -> bool {
    frame.sequence == 0
}

impl FrameScreen {
    /// Checks the recording's next IMU frame.
    pub fn check(&mut self, frame: &ImuFrame) -> Result<(), Rejection> {
        let t0 = *self.first_ns.get_or_insert(frame.timestamp_ns);
        if starts_stream(frame) {
            self.check.source_reset();
        }
        let result = self.check.check(frame);
        if let Err(rejection) = &result {
            self.counts[Reason::of(rejection) as usize] += 1;
            if self.offenders.len() < MAX_OFFENDERS {
                self.offenders.push(Offender {
                    frame: self.frames,
                    sequence: frame.sequence,
                    time_s: (frame.timestamp_ns as i128 - t0 as i128) as f64 * 1e-9,
                    rejection: rejection.clone(),
                });
            }
        }
        self.frames += 1;
        result
    }

    /// Frames checked.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    pub fn rejected(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// Rejections per reason, the reasons that occurred.
    pub fn counts(&self) -> impl Iterator<Item = (Reason, u64)> + '_ {
        Reason::ALL
            .iter()
            .zip(self.counts)
            .filter(|(_, n)| *n > 0)
            .map(|(r, n)| (*r, n))
    }

    /// What ingest counted: accepted frames, lost frames between them, time jumps,
    /// missing samples, restarts.
    pub fn ingest(&self) -> &IngestCounts {
        &self.check.counts
    }
}

impl fmt::Display for FrameScreen {
    /// `3 of 60 frames rejected by the frame checks of live ingest: 2 not finite, 1
    /// out of order`, or `all 60 frames pass the frame checks of live ingest`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let rejected = self.rejected();
        if rejected == 0 {
            return write!(
                f,
                "all {} frames pass the frame checks of live ingest",
                self.frames
            );
        }
        write!(
            f,
            "{rejected} of {} frames rejected by the frame checks of live ingest: ",
            self.frames
        )?;
        for (i, (reason, n)) in self.counts().enumerate() {
            write!(f, "{}{n} {}", if i > 0 { ", " } else { "" }, reason.name())?;
        }
        Ok(())
    }
}

enum Assembly {
    Live {
        pipeline: Box<SubjectPipeline>,
        /// Its Newton–Euler results.
        data: Box<Data>,
        /// The filter's delay, frames.
        delay_frames: u64,
        /// Hand-load changes not yet handed to the pipeline (sensor time ns, kg).
        pending: VecDeque<(u64, f64)>,
    },
    ZeroPhase {
        pipeline: Box<ZeroPhasePipeline>,
        /// The hand-load changes so far (sensor time ns, kg), time-ordered.
        loads: Vec<(u64, f64)>,
    },
}

/// A recording run frame by frame: hand it the recording's hand-load changes and IMU
/// frames in file order, take the rows and alerts as they come.
pub struct RecordingRun {
    assembly: Assembly,
    pub screen: FrameScreen,
    /// Output rows since the caller last took them, in time order.
    pub rows: Vec<Row>,
    /// Alert events since the caller last took them.
    pub alerts: Vec<Alert>,
}

impl RecordingRun {
    /// A run of a recording made at `config.rate_hz`.
    pub fn new(model: &Model, config: PipelineConfig, filtering: Filtering) -> Result<Self, RecordingError> {
        let assembly = match filtering {
            Filtering::Live => {
                let pipeline = SubjectPipeline::new(model, config)?;
                let delay_frames = (pipeline.delay_ns as f64 * 1e-9 * config.rate_hz).round() as u64;
                Assembly::Live {
                    pipeline: Box::new(pipeline),
                    data: Box::new(Data::new(model)),
                    delay_frames,
                    pending: VecDeque::new(),
                }
            }
            Filtering::ZeroPhase => Assembly::ZeroPhase {
                pipeline: Box::new(ZeroPhasePipeline::new(model, config)?),
                loads: Vec::new(),
            },
        };
        Ok(RecordingRun {
            assembly,
            screen: FrameScreen::default(),
            rows: Vec::new(),
            alerts: Vec::new(),
        })
    }

    /// The zero-phase pipeline, to read or change its windows (`None` for live
    /// filtering).
    pub fn zero_phase(&mut self) -> Option<&mut ZeroPhasePipeline> {
        match &mut self.assembly {
            Assembly::ZeroPhase { pipeline, .. } => Some(pipeline),
            Assembly::Live { .. } => None,
        }
    }

    /// The calibration in use, once the first still N-pose was found.
    pub fn calibration(&self) -> Option<&crate::pipeline::calibrate::Calibration> {
        match &self.assembly {
            Assembly::Live { pipeline, .. } => pipeline.calibration.as_ref(),
            Assembly::ZeroPhase { pipeline, .. } => pipeline.calibration(),
        }
    }

    /// Takes `calibration` before the first frame (see
    /// [`SubjectPipeline::set_calibration`], [`ZeroPhasePipeline::set_calibration`]).
    pub fn set_calibration(&mut self, model: &Model, calibration: crate::pipeline::calibrate::Calibration) {
        match &mut self.assembly {
            Assembly::Live { pipeline, .. } => pipeline.set_calibration(model, calibration),
            Assembly::ZeroPhase { pipeline, .. } => pipeline.set_calibration(model, calibration),
        }
    }

    /// A hand-load change (sensor time ns, kg) as recorded; changes come in time order.
    pub fn hand_load(&mut self, t_ns: u64, kg: f64) {
        match &mut self.assembly {
            Assembly::Live { pending, .. } => pending.push_back((t_ns, kg)),
            Assembly::ZeroPhase { loads, .. } => loads.push((t_ns, kg)),
        }
    }

    /// The recording's next IMU frame: checked, then through the pipeline; rows and
    /// alerts it completes are appended to [`Self::rows`] and [`Self::alerts`].
    pub fn frame(&mut self, model: &Model, f: &ImuFrame) -> Result<(), RecordingError> {
        match &mut self.assembly {
            Assembly::Live {
                pipeline,
                data,
                delay_frames,
                pending,
            } => {
                while let Some(&(t_ns, kg)) = pending.front().filter(|l| l.0 <= f.timestamp_ns) {
                    pipeline.set_hand_load(t_ns, kg);
                    pending.pop_front();
                }
                if starts_stream(f) {
                    pipeline.source_reset();
                    self.alerts.extend(pipeline.alerts().copied());
                }
                if self.screen.check(f).is_err() {
                    return Ok(());
                }
                match pipeline.process(model, f, data)? {
                    Outcome::WaitingForNPose(..) | Outcome::Calibrated { .. } => return Ok(()),
                    _ => {}
                }
                self.alerts.extend(pipeline.alerts().copied());
                self.rows.push(Row {
                    sequence: f.sequence,
                    described: f.sequence.saturating_sub(*delay_frames),
                    time_ns: pipeline.estimate_time_ns,
                    flags: pipeline.flags,
                    q: to_array(&pipeline.state.q),
                    hand_load_kg: pipeline.state.hand_load_kg,
                    base_acc_in_base: pipeline.state.base.linear_acc_in_base.into(),
                    named: to_array(&data.named),
                    compression_n: pipeline.compression_n,
                });
            }
            Assembly::ZeroPhase { pipeline, loads } => {
                if self.screen.check(f).is_err() {
                    return Ok(());
                }
                pipeline.process(model, f, loads, &mut self.rows, &mut self.alerts)?;
            }
        }
        Ok(())
    }

    /// The recording ended: the last rows, and the end of alerts still running.
    pub fn finish(&mut self, model: &Model) -> Result<(), RecordingError> {
        match &mut self.assembly {
            Assembly::Live { pipeline, .. } => {
                pipeline.source_reset();
                self.alerts.extend(pipeline.alerts().copied());
            }
            Assembly::ZeroPhase { pipeline, loads } => {
                pipeline.finish(model, loads, &mut self.rows, &mut self.alerts)?
            }
        }
        Ok(())
    }
}
