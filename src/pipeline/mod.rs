//! The per-subject pipeline, as a chain of stages with typed inputs and outputs:
//!
//! 1. [`calibrate`]: IMU frames → the sensor-to-segment [`calibrate::Calibration`]
//!    (from a still N-pose).
//! 2. [`heading`]: each sensor's heading relative to the pelvis sensor's, from the
//!    motion; the frame and the calibration turned into the pelvis sensor's world.
//! 3. [`kinematics`]: an IMU frame and the calibration → [`kinematics::RawKinematics`]
//!    (closed-form joint angles, gyroscope joint rates, the root sensor's signals, flags).
//! 4. Filtering into a [`dynamics::State`](crate::dynamics::State): [`causal`] frame by
//!    frame (delayed, with warm-up and gap flags), or [`zero_phase`] over a whole
//!    stretch of a recording; both derive the base motion with [`base`].
//! 5. [`loads`]: the state → Newton–Euler results ([`Data`]) from the configured
//!    [`Root`] (right foot: every joint; pelvis: from L5/S1 up) and the
//!    [`loads::L5S1`] moments and compression.
//! 6. [`monitor`]: the L5/S1 quantities → alert events.
//!
//! Two assemblies of these stages: [`SubjectPipeline`], live (everything allocated in
//! [`SubjectPipeline::new`]; [`SubjectPipeline::process`] allocates nothing and keeps
//! only what the next frame needs: its Newton–Euler results go to a [`Data`] of the
//! caller's, which a thread running many subjects shares among them), and
//! [`zero_phase_run::ZeroPhasePipeline`], over a recording with the zero-phase filter.
//! [`recording_run`] runs either over a whole recording.
//!
//! Names of frames and rotations: a rotation taking frame-b coordinates to frame a is
//! `a_from_b` (`world_from_segment`); a vector is `<quantity>_in_<frame>`
//! (`acc_in_frame0`).

pub mod angles;
pub mod base;
pub mod calibrate;
pub mod causal;
pub mod ergonomics;
pub mod filter;
pub mod heading;
pub mod kinematics;
pub mod loads;
pub mod monitor;
pub mod recording_run;
pub mod row;
pub mod zero_phase;
pub mod zero_phase_run;

use ergostream_proto::{flags, ImuFrame, SensorSite};

use crate::dynamics::{Data, RneaError, State};
use crate::model::layout::{LayoutError, SensorLayout};
use crate::model::Model;
use angles::PlanError;
use calibrate::{
    Calibration, CalibrationStep, Calibrator, LayoutSource, MissingSensor, SourceCheck, SourceDecision,
    StillnessConfig,
};
use causal::CausalFilter;
use ergonomics::{Ergonomics, ErgonomicsConfig, ErgonomicsError};
use filter::{FilterError, FilterKind};
use heading::{HeadingMode, HeadingStage};
use kinematics::{Kinematics, RawKinematics};
use loads::{LoadsError, LoadsStage, MissingOutput};
use monitor::{Alert, Events, Limits, Monitor, MAX_EVENTS_PER_FRAME};

pub use base::{base_from_sensor, Root, DEFAULT_ROOT};
pub use calibrate::RECALIBRATION_MAX_ANGLE_RAD;

/// A named way of getting angles, rates and accelerations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterChoice {
    pub name: &'static str,
    pub kind: FilterKind,
    /// Joint rates from the gyroscopes (else by differentiating the filtered angles).
    pub rates_from_gyro: bool,
    pub about: &'static str,
}

/// The paper's low-pass: a Butterworth of this order ...
pub const PAPER_ORDER: usize = 6;
/// ... at this cut-off, Hz.
pub const PAPER_CUTOFF_HZ: f64 = 2.5;

/// The paper's low-pass as a causal filter.
pub const PAPER_FILTER: FilterKind = FilterKind::Butterworth {
    order: PAPER_ORDER,
    cutoff_hz: PAPER_CUTOFF_HZ,
};

/// The filters on offer. The default ([`DEFAULT_FILTER`]) was chosen with
/// `ergostream evaluate` (README, "Accuracy").
pub const FILTERS: [FilterChoice; 3] = [
    FilterChoice {
        name: "paper",
        kind: PAPER_FILTER,
        rates_from_gyro: false,
        about:
            "the paper's 6th-order Butterworth at 2.5 Hz on the angles, rates by differences (~256 ms delay)",
    },
    FilterChoice {
        name: "butterworth-fast",
        kind: FilterKind::Butterworth {
            order: 2,
            cutoff_hz: 8.0,
        },
        rates_from_gyro: false,
        about: "2nd-order Butterworth at 8 Hz on the angles, rates by differences (~38 ms delay)",
    },
    FilterChoice {
        name: "sg-gyro",
        kind: FilterKind::SavitzkyGolay { half_window_s: 0.04 },
        rates_from_gyro: true,
        about: "Savitzky-Golay over ±40 ms (9 points at 100 Hz) on the angles and on gyroscope joint rates (40 ms delay)",
    },
];

pub const DEFAULT_FILTER: &str = "sg-gyro";

pub fn filter_choice(name: &str) -> Option<FilterChoice> {
    FILTERS.iter().copied().find(|f| f.name == name)
}

/// How the pipeline of one subject runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineConfig {
    pub filter: FilterChoice,
    /// Where the Newton–Euler pass starts (default [`DEFAULT_ROOT`]).
    pub root: Root,
    /// Nominal frame rate, Hz.
    pub rate_hz: f64,
    pub stillness: StillnessConfig,
    pub limits: Limits,
    /// Gaps up to this many frames are bridged by holding the last sample; longer ones
    /// restart the filters.
    pub max_bridged_gap: u64,
    /// The suit's sensors ([`check_layout`]).
    pub layout: LayoutSource,
    /// How the sensors' headings are taken (default [`heading::DEFAULT_HEADING_MODE`]).
    pub headings: HeadingMode,
    /// The ergonomic scores' settings.
    pub ergonomics: ErgonomicsConfig,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            filter: filter_choice(DEFAULT_FILTER).expect("default filter exists"),
            root: DEFAULT_ROOT,
            rate_hz: 100.0,
            stillness: StillnessConfig::default(),
            limits: Limits::default(),
            max_bridged_gap: 10,
            layout: LayoutSource::Declared(SensorLayout::FULL),
            headings: heading::DEFAULT_HEADING_MODE,
            ergonomics: ErgonomicsConfig::default(),
        }
    }
}

/// Sensors every layout needs from `root`: the pelvis (waist) sensor, the segment the
/// others hang from, and the root's sensor, whose segment is the base the Newton–Euler
/// pass starts from (the right foot's, or the pelvis's own).
pub fn required_sensors(root: Root) -> SensorLayout {
    let sites: &[SensorSite] = match root.site() {
        SensorSite::Waist => &[SensorSite::Waist],
        site => &[SensorSite::Waist, site],
    };
    SensorLayout::of(sites).expect("distinct sites")
}

/// Checks that the pipeline can run a suit of a declared layout from `root`
/// ([`required_sensors`]); a detected one is checked at its still window.
pub fn check_layout(layout: LayoutSource, root: Root) -> Result<(), PipelineError> {
    let LayoutSource::Declared(layout) = layout else {
        return Ok(());
    };
    layout
        .require_pelvis()
        .map_err(|source| PipelineError::Layout { layout, source })?;
    if !layout.contains(root.site()) {
        return Err(PipelineError::NoFootSensor(layout));
    }
    Ok(())
}

/// The layout the kinematics start with: the declared one, or all 16 sensors until a
/// detected one is known.
fn initial_layout(layout: LayoutSource) -> SensorLayout {
    match layout {
        LayoutSource::Declared(l) => l,
        LayoutSource::Detect => SensorLayout::FULL,
    }
}

/// The joints a suit of `layout` leaves without a sensor (held at their N-pose angles),
/// by the model's joint names.
pub fn assumed_joints(model: &Model, layout: SensorLayout) -> Result<Vec<String>, PipelineError> {
    Ok(kinematics_stage(model, layout, false, DEFAULT_ROOT)?.assumed_joints(model))
}

/// Why a pipeline cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error(transparent)]
    Filter(#[from] FilterError),
    #[error(transparent)]
    Output(#[from] MissingOutput),
    #[error(transparent)]
    Loads(#[from] LoadsError),
    #[error("monitor limits: {0}")]
    Limits(#[from] monitor::LimitsError),
    #[error(transparent)]
    Ergonomics(#[from] ErgonomicsError),
    #[error("ergonomics: {0}")]
    ErgonomicsConfig(String),
    #[error("the model has {0} joint variables; the wire format carries 38")]
    Variables(usize),
    #[error("the model has {0} named outputs; the wire format carries 42, L5/S1 extension, lateral flexion and twist first")]
    Outputs(usize),
    #[error("the suit measures {0} segments below the base; the wire format carries 14")]
    Groups(usize),
    #[error("sensor layout {layout}: {source}")]
    Layout {
        layout: SensorLayout,
        #[source]
        source: LayoutError,
    },
    #[error(
        "sensor layout {0}: no `right_foot` sensor: loads from the right foot up (the Newton–Euler \
         base, frame 0) need it; --root pelvis (configuration key `root`) computes them from the \
         pelvis up"
    )]
    NoFootSensor(SensorLayout),
}

/// What one frame did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Not yet calibrated: waiting for a still N-pose (frames still so far, needed).
    WaitingForNPose(usize, usize),
    /// Calibrated from the still window that ended with this frame.
    Calibrated { heading_rad: f64 },
    /// Joint states and loads are ready in the pipeline's fields.
    Output,
    /// Calibrated again (on request) from the window that ended with this frame; the
    /// output is ready as for [`Outcome::Output`].
    Recalibrated { heading_rad: f64 },
    /// A requested re-calibration found a still window that is not the N-pose (a joint
    /// angle, under the current calibration, of `max_angle_rad`); it keeps waiting. The
    /// output is ready as for [`Outcome::Output`].
    RecalibrationRefused { max_angle_rad: f64 },
    /// A new source's first still window checked the calibration it inherited (see
    /// [`SubjectPipeline::new_source`]): kept, replaced (the filters restart) or not
    /// the N-pose (still unverified). The output is ready as for [`Outcome::Output`].
    SourceChecked(SourceCheck),
}

/// Whether `outcome` put a calibration in use that later stages have not seen: a
/// re-calibration, or a new source's window that replaced the calibration or kept it
/// with its own gyroscope biases.
fn calibration_changed(outcome: &Outcome) -> bool {
    matches!(
        outcome,
        Outcome::Recalibrated { .. }
            | Outcome::SourceChecked(SourceCheck {
                decision: SourceDecision::Kept | SourceDecision::Replaced { .. },
                ..
            })
    )
}

/// Checks a model against the wire format's sizes and the configuration's limits;
/// the loads stage from the configuration's root.
fn check_model(model: &Model, config: &PipelineConfig) -> Result<LoadsStage, PipelineError> {
    if model.nv() != ergostream_proto::N_JOINT_VARIABLES {
        return Err(PipelineError::Variables(model.nv()));
    }
    config.limits.validate()?;
    config
        .ergonomics
        .validate()
        .map_err(PipelineError::ErgonomicsConfig)?;
    check_layout(config.layout, config.root)?;
    let loads = LoadsStage::new(model, config.root)?;
    if model.outputs.len() != ergostream_proto::N_NAMED_OUTPUTS || loads.l5s1.moments != [0, 1, 2] {
        return Err(PipelineError::Outputs(model.outputs.len()));
    }
    Ok(loads)
}

/// The flags every output of a pipeline from `root` carries.
fn root_flags(root: Root) -> u32 {
    match root {
        Root::RightFoot => 0,
        Root::Pelvis => flags::PELVIS_ROOT,
    }
}

/// The calibration stage of `config`.
pub(crate) fn calibration_stage(model: &Model, config: &PipelineConfig) -> Calibrator {
    Calibrator::new(
        model,
        config.stillness,
        config.rate_hz,
        config.layout,
        required_sensors(config.root),
    )
}

/// The heading stage of `config`.
fn heading_stage(model: &Model, config: &PipelineConfig) -> HeadingStage {
    HeadingStage::new(
        model,
        config.headings,
        initial_layout(config.layout),
        config.rate_hz,
    )
}

/// The raw kinematics stage for `model`, a suit of `layout` and the base sensor of
/// `root`, checked against the wire format.
fn kinematics_stage(
    model: &Model,
    layout: SensorLayout,
    rates_from_gyro: bool,
    root: Root,
) -> Result<Kinematics, PipelineError> {
    let kinematics = Kinematics::new(model, layout, rates_from_gyro, root)?;
    let groups = kinematics.n_groups();
    if groups != ergostream_proto::N_JOINT_GROUPS {
        return Err(PipelineError::Groups(groups));
    }
    Ok(kinematics)
}

/// Most alert events one output can carry: the monitor's and the scores'.
pub const MAX_PIPELINE_EVENTS: usize = MAX_EVENTS_PER_FRAME + ergonomics::MAX_EVENTS;

/// The live assembly of one subject: calibration → raw kinematics → causal filter →
/// loads → monitor, frame by frame.
pub struct SubjectPipeline {
    pub config: PipelineConfig,
    calibrator: Calibrator,
    pub calibration: Option<Calibration>,
    pub headings: HeadingStage,
    pub kinematics: Kinematics,
    /// The raw kinematics stage's output.
    pub raw: RawKinematics,
    filter: CausalFilter,
    /// The filter's output: the state the loads describe.
    pub state: State,
    loads: LoadsStage,
    /// L5/S1 compression of the last output, N.
    pub compression_n: f64,
    pub monitor: Monitor,
    /// NIOSH per lift, RULA and REBA: the last output's lift and scores, if any.
    pub ergonomics: Ergonomics,
    alerts: Events<MAX_PIPELINE_EVENTS>,
    /// [`flags`] of the last output.
    pub flags: u32,
    /// Sensor time the last output describes (frame time minus the filter delay), ns.
    pub estimate_time_ns: u64,
    pub delay_ns: u64,
    /// Sequence number of the last frame processed since the filters last started.
    last_sequence: Option<u64>,
    /// Pending hand-load changes (sensor time ns, kg), applied when the estimate time
    /// reaches them.
    load_schedule: [(u64, f64); 8],
    load_pending: usize,
}

impl SubjectPipeline {
    pub fn new(model: &Model, config: PipelineConfig) -> Result<Self, PipelineError> {
        let loads = check_model(model, &config)?;
        let kinematics = kinematics_stage(
            model,
            initial_layout(config.layout),
            config.filter.rates_from_gyro,
            config.root,
        )?;
        let filter = CausalFilter::new(model, config.filter, config.rate_hz, config.root)?;
        Ok(SubjectPipeline {
            calibrator: calibration_stage(model, &config),
            calibration: None,
            headings: heading_stage(model, &config),
            kinematics,
            raw: RawKinematics::new(model),
            delay_ns: (filter.delay_samples() / config.rate_hz * 1e9).round() as u64,
            filter,
            state: State::new(model),
            loads,
            compression_n: 0.0,
            monitor: Monitor::new(config.limits),
            ergonomics: Ergonomics::new(model, config.root, config.ergonomics, config.limits)?,
            alerts: Events::default(),
            flags: 0,
            estimate_time_ns: 0,
            last_sequence: None,
            load_schedule: [(0, 0.0); 8],
            load_pending: 0,
            config,
        })
    }

    /// `n` pipelines of one configuration sharing their constants
    /// ([`Self::share_constants`]), as a service worker holds its subjects'.
    pub fn many(model: &Model, config: PipelineConfig, n: usize) -> Result<Vec<Self>, PipelineError> {
        let mut pipelines: Vec<Self> = Vec::with_capacity(n);
        for _ in 0..n {
            let mut p = Self::new(model, config)?;
            if let Some(first) = pipelines.first() {
                p.share_constants(first);
            }
            pipelines.push(p);
        }
        Ok(pipelines)
    }

    /// Shares with `other` the parts derived from the model alone that every frame
    /// reads (see [`Kinematics::share_plan`]); outputs do not change. For the many
    /// pipelines of one worker, whose states do not all stay in the caches.
    pub fn share_constants(&mut self, other: &SubjectPipeline) {
        self.kinematics.share_plan(&other.kinematics);
    }

    /// Whether this pipeline reads `other`'s constants ([`Self::share_constants`]).
    pub fn shares_constants_with(&self, other: &SubjectPipeline) -> bool {
        self.kinematics
            .solver
            .plan
            .is_shared_with(&other.kinematics.solver.plan)
    }

    /// Takes `calibration` (another recording's N-pose, the recording system's own) as
    /// if its still N-pose had just ended: the next frame is output.
    pub fn set_calibration(&mut self, model: &Model, calibration: Calibration) {
        self.calibration = Some(calibration);
        self.calibrator.given();
        self.start_calibrated(model);
    }

    /// The stages set up for the calibration just taken, the kinematics at its N-pose.
    fn start_calibrated(&mut self, model: &Model) {
        let Some(c) = &self.calibration else { return };
        self.kinematics.set_layout(model, c.layout, &mut self.raw);
        self.headings.set_layout(model, c.layout);
        self.headings.calibrated(c);
        self.ergonomics
            .set_assumed(model, &self.kinematics.assumed_joints(model));
        self.kinematics
            .start_at_n_pose(model, c.heading_rad, &mut self.raw);
        self.last_sequence = None;
    }

    /// Calibrate again at the next still N-pose (the current calibration stays in use
    /// until then).
    pub fn request_calibration(&mut self) {
        self.calibrator.request();
    }

    /// Sets the carried hand load (kg) from sensor time `t_ns` on.
    pub fn set_hand_load(&mut self, t_ns: u64, kg: f64) {
        if self.load_pending == self.load_schedule.len() {
            // Full: apply the oldest at once.
            self.state.hand_load_kg = self.load_schedule[0].1;
            self.load_schedule.copy_within(1.., 0);
            self.load_pending -= 1;
        }
        self.load_schedule[self.load_pending] = (t_ns, kg);
        self.load_pending += 1;
    }

    /// Alert events raised by the last output.
    pub fn alerts(&self) -> impl Iterator<Item = &Alert> {
        self.alerts.iter()
    }

    /// The frames now come from another source than the calibration's (a restart, a
    /// new publisher): as [`Self::source_reset`], and the calibration in use is only
    /// provisional. Its outputs carry [`flags::UNVERIFIED_CALIBRATION`] until the new
    /// source's first still window has kept or replaced it
    /// ([`calibrate::SourceDecision`]); a requested re-calibration meanwhile takes the
    /// next still window as the N-pose.
    pub fn new_source(&mut self) {
        self.source_reset();
        if self.calibration.is_some() {
            self.calibrator.verify();
        }
    }

    /// The last still window that could not calibrate for want of a sensor (cleared by
    /// a calibration): a declared sensor that does not report, or a detected layout
    /// without a required one.
    pub fn missing_sensor(&self) -> Option<MissingSensor> {
        self.calibrator.missing
    }

    /// The joints the suit's layout leaves without a sensor, held at their N-pose
    /// angles (a detected layout's once it is calibrated).
    pub fn assumed_joints(&self, model: &Model) -> Vec<String> {
        self.kinematics.assumed_joints(model)
    }

    /// Whether the calibration in use waits for the current source to confirm it.
    pub fn calibration_unverified(&self) -> bool {
        self.calibration.is_some() && self.calibrator.unverified()
    }

    /// The stream's source went away: active alerts end now (their end events are in
    /// [`Self::alerts`]), and the next frame starts afresh (filters restart,
    /// calibration is kept).
    pub fn source_reset(&mut self) {
        self.alerts.clear();
        self.interrupt_alerts();
        self.last_sequence = None;
    }

    fn interrupt_alerts(&mut self) {
        let sequence = self.last_sequence.unwrap_or(0);
        for alert in self.monitor.interrupt(sequence) {
            self.alerts.push(*alert);
        }
        self.ergonomics.interrupt(sequence);
        for alert in self.ergonomics.alerts() {
            self.alerts.push(*alert);
        }
    }

    fn restart_filters(&mut self) {
        self.filter.restart();
        self.interrupt_alerts();
    }

    /// Processes one checked frame (see `ingest`). The loads stage's Newton–Euler
    /// results go to `data` (Pinocchio's split: what a frame computes is not kept
    /// between frames, so the pipelines one thread runs in turn share one `Data`, which
    /// stays in its caches); they are valid for this frame's output until `data` is
    /// used again. `named[0..3]` are the L5/S1 extension, lateral flexion and twist,
    /// N m; with root pelvis the frames below L5/S1 hold zero.
    pub fn process(
        &mut self,
        model: &Model,
        frame: &ImuFrame,
        data: &mut Data,
    ) -> Result<Outcome, RneaError> {
        self.alerts.clear();
        self.ergonomics.clear_outputs();
        let inherited = self.calibration_unverified();
        let step = self.calibrator.process(frame, &self.raw.q, &mut self.calibration);
        let outcome = match step {
            CalibrationStep::Waiting(n, need) => return Ok(Outcome::WaitingForNPose(n, need)),
            CalibrationStep::First { heading_rad } => {
                self.start_calibrated(model);
                return Ok(Outcome::Calibrated { heading_rad });
            }
            CalibrationStep::Kept => Outcome::Output,
            CalibrationStep::Recalibrated { heading_rad } => Outcome::Recalibrated { heading_rad },
            CalibrationStep::Refused { max_angle_rad } => Outcome::RecalibrationRefused { max_angle_rad },
            CalibrationStep::Checked(check) => Outcome::SourceChecked(check),
        };
        // Replacing another source's calibration shifts every angle at once: the filters
        // start again rather than read the step as motion.
        let replaced = matches!(
            outcome,
            Outcome::Recalibrated { .. }
                | Outcome::SourceChecked(SourceCheck {
                    decision: SourceDecision::Replaced { .. },
                    ..
                })
        );
        if inherited && replaced {
            self.last_sequence = None;
        }
        // A detected layout can change with a new calibration: its newly assumed joints
        // go to the N-pose at once.
        if let Some(c) = self.calibration.as_ref().filter(|_| replaced) {
            if self.kinematics.set_layout(model, c.layout, &mut self.raw) {
                self.headings.set_layout(model, c.layout);
                self.ergonomics
                    .set_assumed(model, &self.kinematics.assumed_joints(model));
                self.last_sequence = None;
            }
        }
        if let (Some(c), true) = (&self.calibration, calibration_changed(&outcome)) {
            self.headings.calibrated(c);
        }
        // Sequence gaps: bridge short ones by holding the last sample.
        match self.last_sequence {
            None => self.restart_filters(),
            Some(seq) => {
                let gap = frame.sequence.saturating_sub(seq + 1);
                if gap > self.config.max_bridged_gap {
                    self.restart_filters();
                } else {
                    self.filter.bridge(gap, &self.raw);
                }
            }
        }
        self.last_sequence = Some(frame.sequence);
        let Some(calibration) = &self.calibration else {
            return Ok(Outcome::WaitingForNPose(0, 0));
        };
        let (turned, calibration) = self.headings.process(frame, calibration);
        self.kinematics.process(turned, calibration, &mut self.raw);
        let filter_flags = self.filter.process(&self.raw, &mut self.state);
        self.estimate_time_ns = frame.timestamp_ns.saturating_sub(self.delay_ns);
        while self.load_pending > 0 && self.load_schedule[0].0 <= self.estimate_time_ns {
            self.state.hand_load_kg = self.load_schedule[0].1;
            self.load_schedule.copy_within(1.., 0);
            self.load_pending -= 1;
        }
        let l5s1 = self.loads.process(model, &self.state, data)?;
        self.compression_n = l5s1.compression_n;
        self.flags = self.raw.flags | filter_flags | root_flags(self.config.root) | self.headings.flags();
        if self.calibration_unverified() {
            self.flags |= flags::UNVERIFIED_CALIBRATION;
        }
        if self.flags & flags::WARMING_UP == 0 {
            let events = self
                .monitor
                .process(self.estimate_time_ns, frame.sequence, l5s1.values());
            for alert in events {
                self.alerts.push(*alert);
            }
            self.ergonomics.process(
                model,
                self.estimate_time_ns,
                frame.sequence,
                &self.state.q,
                &self.state.base.linear_acc_in_base,
                self.state.hand_load_kg,
            );
            for alert in self.ergonomics.alerts() {
                self.alerts.push(*alert);
            }
        }
        Ok(outcome)
    }
}
