//! The whole pipeline over a session, in-process, as fast as the machine goes, read
//! record by record.
//!
//! - `--live`: the live pipeline, frame by frame, as `run` would.
//! - `--offline` (default): the whole recording is known, so the paper's filter runs
//!   zero-phase (6th-order Butterworth at 2.5 Hz, forward and backward) on the raw
//!   joint angles and the raw base signals, in overlapping windows of a long stretch
//!   ([`crate::pipeline::zero_phase_run`]); rates and accelerations are central differences;
//!   nothing is delayed.
//!
//! Every IMU frame goes through the frame checks of live ingest first
//! ([`FrameScreen`]); the analysis reports what they rejected. Rows and alerts go to a
//! [`Sink`] as they are produced ([`super::outputs::Writer`] writes them), so memory
//! does not grow with the session: what is kept are the lifts, the truth of frames
//! whose rows are still to come, and the frame checks' first offenders.
//!
//! The results include the per-lift peaks (the paper's table 7 quantities). A lift is
//! an episode with a hand load above zero (from the session's hand-load records), or
//! without them, an episode of L5/S1 extension above the lift level.

use std::collections::VecDeque;
use std::io::Read;
use std::time::Instant;

use ergostream_proto::{status, SensorSite, TruthFrame};

use crate::dynamics::RneaError;
use crate::ergo::format::{Record, SessionError, SessionReader};
use crate::ergo::reader::mass_change;
use crate::model::layout::SensorLayout;
use crate::model::Model;
use crate::pipeline::calibrate::{Calibration, LayoutSource};
use crate::pipeline::ergonomics::{Ergonomics, ErgonomicsError, LiftScore, ScoreSample, TimeAtLevel};
use crate::pipeline::loads::{L5S1Outputs, MissingOutput, TruthLoads};
use crate::pipeline::monitor::{Alert, Phase};
use crate::pipeline::recording_run::{FrameScreen, RecordingError, RecordingRun};
use crate::pipeline::{assumed_joints, PipelineConfig, PipelineError};

pub use crate::pipeline::recording_run::{Filtering, Row};

/// Peaks of one lift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lift {
    pub start_ns: u64,
    pub end_ns: u64,
    /// Largest |value| over the lift: extension, lateral flexion, twist (N m),
    /// compression (N).
    pub peaks: [f64; 4],
    /// The NIOSH equation of a lift with a hand load (the session's hand-load records).
    pub niosh: Option<LiftScore>,
}

/// Where an analysis' rows, alert events and score samples go, in the order they are
/// produced.
pub trait Sink {
    type Error;
    fn rows(&mut self, rows: &[Row]) -> Result<(), Self::Error>;
    fn alerts(&mut self, alerts: &[Alert]) -> Result<(), Self::Error>;
    /// RULA and REBA samples; a sink that keeps no scores takes them and drops them.
    fn scores(&mut self, _scores: &[ScoreSample]) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// What an analysis found.
pub struct Analysis<S> {
    /// IMU frames read.
    pub frames: u64,
    /// Sensor time of the session's first IMU frame, ns.
    pub first_frame_ns: Option<u64>,
    /// Output rows.
    pub rows: u64,
    /// The frame checks: what they rejected, why, and the first offenders.
    pub screen: FrameScreen,
    /// Alert events, and the starts among them.
    pub alert_events: u64,
    pub alert_starts: u64,
    pub lifts: Vec<Lift>,
    /// Time at each RULA and REBA action level over the session.
    pub time_at_level: TimeAtLevel,
    /// Score samples (RULA and REBA).
    pub score_samples: u64,
    /// The session's sensor layout (its header's).
    pub layout: SensorLayout,
    /// The joints it has no sensor for, held at their N-pose angles (model joint names).
    pub assumed_joints: Vec<String>,
    /// Sensors with a sample in an accepted frame (bit i: sensor i).
    pub seen_sensors: u32,
    /// Right-foot rates derived from orientations (an imported table).
    pub derived_rates: bool,
    /// Frames whose root sensor lacks the signals the root needs
    /// ([`crate::pipeline::Root::lacks_signals`]).
    pub base_signals_lacking: u64,
    /// Against the session's truth records, where it has them: RMSE of L5/S1
    /// extension, lateral flexion, twist (N m) and compression (N), the true peak
    /// extension, and the frames compared.
    pub truth_rmse: Option<([f64; 4], f64, usize)>,
    /// Sensor time of the still N-pose the calibration came from (ns) and the heading
    /// it found (rad); `None` when none was found.
    pub calibration: Option<(u64, f64)>,
    /// Why reading stopped before the end of the file (the records before it were
    /// analysed).
    pub damage: Option<SessionError>,
    /// Wall-clock time reading records, in the pipeline (with the lifts and the truth),
    /// and handing rows to the sink, s.
    pub reading_s: f64,
    pub pipeline_s: f64,
    pub sink_s: f64,
    /// The sink, made when the first rows or alerts were ready.
    pub sink: Option<S>,
}

impl<S> Analysis<S> {
    /// Frames through the pipeline per second of its wall-clock time.
    pub fn frames_per_s(&self) -> f64 {
        self.frames as f64 / self.pipeline_s.max(1e-9)
    }
}

/// Why a session could not be analysed.
#[derive(Debug, thiserror::Error)]
pub enum AnalyzeError<E> {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error("the model")]
    Model(#[from] MissingOutput),
    #[error("inverse dynamics of the truth")]
    Truth(#[from] RneaError),
    #[error("the ergonomic scores")]
    Ergonomics(#[from] ErgonomicsError),
    #[error("writing the outputs")]
    Sink(#[source] E),
}

/// Records read at a time (one timing of reading, then of the pipeline).
const READ_BATCH: usize = 1024;

/// Truth frames kept for rows still to come (more than a zero-phase window's).
const TRUTH_BACKLOG: usize = 1 << 16;

/// Analyses the session `reader` reads, made at `config.rate_hz` with the sensors its
/// header declares (`config.layout` is not used): the live assembly, or zero-phase
/// (`config.filter` then not used); calibrated by `given` from the first frame on, or
/// without it at the first still N-pose as it comes ([`super::calibration`]). Rows and
/// alerts go to the sink `make_sink` makes, given the sensor time of the session's
/// first IMU frame, when the first of them are ready: a session without output makes
/// none.
pub fn analyze<R: Read, S: Sink>(
    model: &Model,
    reader: &mut SessionReader<R>,
    mut config: PipelineConfig,
    filtering: Filtering,
    given: Option<Calibration>,
    make_sink: impl FnOnce(u64) -> Result<S, S::Error>,
) -> Result<Analysis<S>, AnalyzeError<S::Error>> {
    let setup = |e: PipelineError| AnalyzeError::Recording(RecordingError::Setup(e));
    let l5s1 = L5S1Outputs::find(model).map_err(|e| setup(e.into()))?;
    let layout = reader.header.layout().map_err(|source| {
        setup(PipelineError::Layout {
            layout: SensorLayout::from_mask(0),
            source,
        })
    })?;
    config.layout = LayoutSource::Declared(layout);
    let assumed_joints = assumed_joints(model, layout).map_err(setup)?;
    let mut run = RecordingRun::new(model, config, filtering)?;
    if let Some(c) = given {
        run.set_calibration(model, c);
    }
    // The scores are taken from the rows, whichever assembly made them (the live
    // pipeline's own score alerts are left out for these).
    let mut ergonomics = Ergonomics::new(model, config.root, config.ergonomics, config.limits)?;
    ergonomics.set_assumed(model, &assumed_joints);
    let mut niosh: Vec<LiftScore> = Vec::new();
    let mut scores: Vec<ScoreSample> = Vec::new();
    let mut last_row_ns: Option<u64> = None;
    let mut truth = TruthMatch::new(model, l5s1)?;
    let lift_nm = config.limits.lift_extension_nm;
    let mut lifts = [LiftTracker::new(true, lift_nm), LiftTracker::new(false, lift_nm)];
    let mut has_loads = false;
    let mut make_sink = Some(make_sink);
    let mut a = Analysis {
        frames: 0,
        first_frame_ns: None,
        rows: 0,
        screen: FrameScreen::default(),
        alert_events: 0,
        alert_starts: 0,
        lifts: Vec::new(),
        time_at_level: TimeAtLevel::default(),
        score_samples: 0,
        layout,
        assumed_joints,
        seen_sensors: 0,
        derived_rates: false,
        base_signals_lacking: 0,
        truth_rmse: None,
        calibration: None,
        damage: None,
        reading_s: 0.0,
        pipeline_s: 0.0,
        sink_s: 0.0,
        sink: None,
    };
    let mut batch = Vec::with_capacity(READ_BATCH);
    loop {
        let started = Instant::now();
        while batch.len() < READ_BATCH {
            match reader.next_record() {
                Some(Ok(r)) => batch.push(r),
                Some(Err(e)) => {
                    a.damage = Some(e);
                    break;
                }
                None => break,
            }
        }
        let last = batch.len() < READ_BATCH;
        a.reading_s += started.elapsed().as_secs_f64();
        let started = Instant::now();
        for record in batch.drain(..) {
            match record {
                Record::Imu(f) => {
                    a.frames += 1;
                    a.first_frame_ns.get_or_insert(f.timestamp_ns);
                    let foot = &f.samples[SensorSite::RightFoot as usize];
                    a.derived_rates |= f.valid_mask != 0 && foot.status & status::GYRO_DERIVED != 0;
                    a.base_signals_lacking += u64::from(config.root.lacks_signals(&f));
                    let rejected = run.screen.rejected();
                    run.frame(model, &f)?;
                    if run.screen.rejected() == rejected {
                        a.seen_sensors |= f.valid_mask;
                    }
                }
                Record::Truth(t) => truth.push(model, &t)?,
                Record::HandLoad(h) => {
                    if let Some((t_ns, kg)) = mass_change(&h) {
                        has_loads |= kg > 0.0;
                        run.hand_load(t_ns, kg);
                    }
                }
                Record::Annotation(_) | Record::Alert(_) | Record::NPose(_) => {}
            }
        }
        if last {
            run.finish(model)?;
        }
        run.alerts.retain(|a| a.quantity.is_l5s1());
        for r in &run.rows {
            truth.row(r);
            lifts.iter_mut().for_each(|l| l.row(r, &l5s1));
            if r.flags & ergostream_proto::flags::WARMING_UP != 0 {
                continue;
            }
            if last_row_ns.is_some_and(|t| r.time_ns > t + LIFT_BREAK_NS) {
                ergonomics.interrupt(r.sequence);
                run.alerts.extend(ergonomics.alerts());
            }
            last_row_ns = Some(r.time_ns);
            let base_acc = nalgebra::Vector3::from(r.base_acc_in_base);
            ergonomics.process(model, r.time_ns, r.sequence, &r.q, &base_acc, r.hand_load_kg);
            niosh.extend(ergonomics.lift_score);
            scores.extend(ergonomics.sample);
            run.alerts.extend(ergonomics.alerts());
        }
        a.pipeline_s += started.elapsed().as_secs_f64();
        let started = Instant::now();
        if last {
            ergonomics.interrupt(0);
            run.alerts.extend(ergonomics.alerts());
        }
        if !run.rows.is_empty() || !run.alerts.is_empty() || !scores.is_empty() {
            let sink = match &mut a.sink {
                Some(s) => s,
                None => {
                    let make = make_sink.take().expect("the sink is made once");
                    a.sink
                        .insert(make(a.first_frame_ns.unwrap_or(0)).map_err(AnalyzeError::Sink)?)
                }
            };
            sink.rows(&run.rows).map_err(AnalyzeError::Sink)?;
            sink.alerts(&run.alerts).map_err(AnalyzeError::Sink)?;
            sink.scores(&scores).map_err(AnalyzeError::Sink)?;
            a.score_samples += scores.len() as u64;
            scores.clear();
            a.rows += run.rows.len() as u64;
            a.alert_events += run.alerts.len() as u64;
            a.alert_starts += run.alerts.iter().filter(|e| e.phase == Phase::Start).count() as u64;
            run.rows.clear();
            run.alerts.clear();
        }
        a.sink_s += started.elapsed().as_secs_f64();
        if last {
            break;
        }
    }
    let [by_load, by_extension] = lifts;
    a.lifts = if has_loads { by_load } else { by_extension }.finish();
    // Each load episode's NIOSH result: the one that starts within it.
    for l in &mut a.lifts {
        l.niosh = niosh
            .iter()
            .find(|n| n.start_ns >= l.start_ns && n.start_ns <= l.end_ns)
            .copied();
    }
    a.time_at_level = ergonomics.time_at_level;
    a.truth_rmse = truth.rmse();
    a.calibration = run.calibration().map(|c| (c.timestamp_ns, c.heading_rad));
    a.screen = run.screen;
    Ok(a)
}

/// The truth of the frames rows are still to describe, against those rows.
struct TruthMatch {
    loads: TruthLoads,
    l5s1: L5S1Outputs,
    /// (sequence, L5/S1 values) in file order.
    pending: VecDeque<(u64, [f64; 4])>,
    squares: [f64; 4],
    peak: f64,
    n: usize,
}

impl TruthMatch {
    fn new(model: &Model, l5s1: L5S1Outputs) -> Result<Self, MissingOutput> {
        Ok(TruthMatch {
            loads: TruthLoads::new(model)?,
            l5s1,
            pending: VecDeque::new(),
            squares: [0.0; 4],
            peak: 0.0,
            n: 0,
        })
    }

    fn push(&mut self, model: &Model, t: &TruthFrame) -> Result<(), RneaError> {
        let values = self.loads.process(model, t)?.values();
        if self.pending.len() == TRUTH_BACKLOG {
            self.pending.pop_front();
        }
        self.pending.push_back((t.sequence, values));
        Ok(())
    }

    /// Compares a row with the truth of the instant it describes, if read; the truth
    /// of earlier instants is dropped (rows come in time order).
    fn row(&mut self, r: &Row) {
        while self.pending.front().is_some_and(|t| t.0 < r.described) {
            self.pending.pop_front();
        }
        let Some(&(sequence, want)) = self.pending.front() else {
            return;
        };
        if sequence != r.described {
            return;
        }
        let got = [
            r.named[self.l5s1.moments[0]],
            r.named[self.l5s1.moments[1]],
            r.named[self.l5s1.moments[2]],
            r.compression_n,
        ];
        for i in 0..4 {
            self.squares[i] += (got[i] - want[i]).powi(2);
        }
        self.peak = self.peak.max(want[0]);
        self.n += 1;
    }

    fn rmse(&self) -> Option<([f64; 4], f64, usize)> {
        let n = self.n;
        (n > 0).then(|| (self.squares.map(|s| (s / n as f64).sqrt()), self.peak, n))
    }
}

/// Longest break in the data a lift spans, ns.
const LIFT_BREAK_NS: u64 = 1_000_000_000;

/// Lifts as rows come: hand-load episodes (`by_load`), or extension episodes above
/// `lift_nm` (ending below half of it).
struct LiftTracker {
    by_load: bool,
    lift_nm: f64,
    current: Option<Lift>,
    done: Vec<Lift>,
}

impl LiftTracker {
    fn new(by_load: bool, lift_nm: f64) -> Self {
        LiftTracker {
            by_load,
            lift_nm,
            current: None,
            done: Vec::new(),
        }
    }

    fn row(&mut self, r: &Row, l5s1: &L5S1Outputs) {
        if r.flags & ergostream_proto::flags::WARMING_UP != 0 {
            return;
        }
        // A lift does not span a break in the data.
        if let Some(l) = self.current.filter(|l| r.time_ns > l.end_ns + LIFT_BREAK_NS) {
            self.done.push(l);
            self.current = None;
        }
        let ext = r.named[l5s1.moments[0]];
        let on = if self.by_load {
            r.hand_load_kg > 0.0
        } else if self.current.is_some() {
            ext >= 0.5 * self.lift_nm
        } else {
            ext >= self.lift_nm
        };
        match (&mut self.current, on) {
            (None, true) => {
                self.current = Some(Lift {
                    start_ns: r.time_ns,
                    end_ns: r.time_ns,
                    peaks: [0.0; 4],
                    niosh: None,
                })
            }
            (Some(l), false) => {
                self.done.push(*l);
                self.current = None;
            }
            _ => {}
        }
        if let Some(l) = &mut self.current {
            l.end_ns = r.time_ns;
            let v = [
                r.named[l5s1.moments[0]],
                r.named[l5s1.moments[1]],
                r.named[l5s1.moments[2]],
                r.compression_n,
            ];
            for (p, x) in l.peaks.iter_mut().zip(v) {
                *p = p.max(x.abs());
            }
        }
    }

    fn finish(mut self) -> Vec<Lift> {
        self.done.extend(self.current);
        self.done
    }
}
