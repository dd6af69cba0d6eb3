//! The offline assembly, for a recording known in whole: calibration → headings → raw kinematics
//! → contiguous stretches (short gaps interpolated) → zero-phase filter (the paper's
//! Butterworth, forward and backward) with central differences → loads → monitor.
//! Nothing is delayed: each output describes its own frame.
//!
//! A stretch is filtered in windows, so memory does not grow with the recording: once
//! a stretch holds `core` samples to output beyond those already output and
//! `margin` ([`ZeroPhaseFilter::settling_samples`]) after them, the stretch so far is
//! filtered, those `core` samples are output, and all but the last `2 margin` samples
//! are dropped; the next window starts `margin` samples before its first output. The
//! outputs differ from filtering the whole stretch at once by the start-up transient at
//! the window's cut ends, decayed below `f64::EPSILON` of its size over the margin (a
//! test bounds the difference). A stretch shorter than `core + margin` samples is
//! filtered whole.

use ergostream_proto::ImuFrame;

use super::calibrate::{Calibration, CalibrationStep, Calibrator};
use super::heading::HeadingStage;
use super::kinematics::{Kinematics, RawKinematics};
use super::loads::LoadsStage;
use super::monitor::{Alert, Monitor};
use super::row::{to_array, Row};
use super::zero_phase::{Stretch, ZeroPhaseFilter};
use super::{
    calibration_changed, calibration_stage, check_model, heading_stage, initial_layout, kinematics_stage,
    root_flags, Outcome, PipelineConfig, PipelineError, PAPER_CUTOFF_HZ, PAPER_ORDER,
};
use crate::dynamics::{Data, RneaError, State};
use crate::model::Model;

/// Longest gap (frames) a stretch bridges by interpolation; longer gaps and source
/// restarts start a new stretch.
pub const MAX_INTERPOLATED_GAP: u64 = 100;

/// Outputs of a window by default, in margins ([`ZeroPhaseFilter::settling_samples`]):
/// 14 240 samples (142 s) at 100 Hz for the paper's filter.
pub const WINDOW_MARGINS: usize = 16;

/// Samples a window's buffers are allocated for at most (longer windows grow).
const PREALLOCATED: usize = 1 << 16;

/// The offline assembly of one subject's recording.
pub struct ZeroPhasePipeline {
    calibrator: Calibrator,
    calibration: Option<Calibration>,
    headings: HeadingStage,
    kinematics: Kinematics,
    raw: RawKinematics,
    /// The current stretch's unfiltered samples from the current window's start.
    stretch: Stretch,
    /// The current window, filtered.
    filtered: Stretch,
    /// Samples at the start of `stretch` already output (the window's left margin).
    output: usize,
    /// Samples kept from a window's cut ends, and samples a window outputs.
    margin: usize,
    core: usize,
    filter: ZeroPhaseFilter,
    state: State,
    loads: LoadsStage,
    data: Data,
    monitor: Monitor,
    /// Flags of every row (the root's).
    flags: u32,
}

impl ZeroPhasePipeline {
    /// The calibration in use, once the first still N-pose was found.
    pub fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    /// For a recording at `config.rate_hz` (`config.filter` is not used: the filter is
    /// the paper's, zero-phase), with windows of [`WINDOW_MARGINS`] margins.
    pub fn new(model: &Model, config: PipelineConfig) -> Result<Self, PipelineError> {
        let loads = check_model(model, &config)?;
        let filter =
            ZeroPhaseFilter::butterworth(model, config.root, PAPER_ORDER, PAPER_CUTOFF_HZ, config.rate_hz)?;
        let margin = filter.settling_samples();
        let core = WINDOW_MARGINS * margin;
        let capacity = (core + 2 * margin + MAX_INTERPOLATED_GAP as usize + 1).min(PREALLOCATED);
        Ok(ZeroPhasePipeline {
            calibrator: calibration_stage(model, &config),
            calibration: None,
            headings: heading_stage(model, &config),
            kinematics: kinematics_stage(model, initial_layout(config.layout), false, config.root)?,
            raw: RawKinematics::new(model),
            stretch: Stretch::with_capacity(model.nv(), capacity),
            filtered: Stretch::with_capacity(model.nv(), capacity),
            output: 0,
            margin,
            core,
            filter,
            state: State::new(model),
            loads,
            data: Data::new(model),
            monitor: Monitor::new(config.limits),
            flags: root_flags(config.root),
        })
    }

    /// Takes `calibration` (found anywhere in the recording, another recording's, the
    /// recording system's own) before the first frame: every frame is output.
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
        self.kinematics
            .start_at_n_pose(model, c.heading_rad, &mut self.raw);
    }

    /// Samples a window keeps from its cut ends, and samples it outputs.
    pub fn window(&self) -> (usize, usize) {
        (self.margin, self.core)
    }

    /// Windows of `core` outputs (at least 1; `usize::MAX`: every stretch filtered
    /// whole).
    pub fn set_window(&mut self, core: usize) {
        self.core = core.max(1);
    }

    /// Takes one checked frame. A stretch the frame ends (after a long gap or a source
    /// restart) is filtered and its rows and alerts appended, as are those of a window
    /// the frame completes; `hand_loads` are the recording's time-ordered hand-load
    /// changes (sensor time ns, kg), up to at least the times of those rows.
    pub fn process(
        &mut self,
        model: &Model,
        frame: &ImuFrame,
        hand_loads: &[(u64, f64)],
        rows: &mut Vec<Row>,
        alerts: &mut Vec<Alert>,
    ) -> Result<Outcome, RneaError> {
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
        let Some(calibration) = &self.calibration else {
            return Ok(Outcome::WaitingForNPose(0, 0));
        };
        if calibration_changed(&outcome) {
            self.headings.calibrated(calibration);
        }
        let (turned, calibration) = self.headings.process(frame, calibration);
        self.kinematics.process(turned, calibration, &mut self.raw);
        if let Some((last_sequence, _)) = self.stretch.last() {
            match frame.sequence.checked_sub(last_sequence.saturating_add(1)) {
                Some(gap) if gap <= MAX_INTERPOLATED_GAP => {
                    self.stretch.interpolate(gap, frame.timestamp_ns, &self.raw)
                }
                _ => self.close_stretch(model, hand_loads, rows, alerts)?,
            }
        }
        self.stretch.push(frame.sequence, frame.timestamp_ns, &self.raw);
        if self.stretch.len() >= self.output.saturating_add(self.core).saturating_add(self.margin) {
            self.filter_window(model, hand_loads, rows, alerts)?;
        }
        Ok(outcome)
    }

    /// The recording ended: its last stretch is filtered and its rows and alerts
    /// appended.
    pub fn finish(
        &mut self,
        model: &Model,
        hand_loads: &[(u64, f64)],
        rows: &mut Vec<Row>,
        alerts: &mut Vec<Alert>,
    ) -> Result<(), RneaError> {
        self.close_stretch(model, hand_loads, rows, alerts)
    }

    /// Filters the stretch so far and outputs its samples up to `margin` before its
    /// end; keeps the `margin` samples before those as the next window's start.
    fn filter_window(
        &mut self,
        model: &Model,
        hand_loads: &[(u64, f64)],
        rows: &mut Vec<Row>,
        alerts: &mut Vec<Alert>,
    ) -> Result<(), RneaError> {
        let end = self.stretch.len() - self.margin;
        self.filtered.copy_from(&self.stretch);
        self.filter.process(&mut self.filtered);
        self.output_samples(model, self.output..end, hand_loads, rows, alerts)?;
        let start = end.saturating_sub(self.margin);
        self.stretch.drain_front(start);
        self.output = end - start;
        Ok(())
    }

    /// Filters the rest of the stretch and outputs it; alerts still running end with
    /// it.
    fn close_stretch(
        &mut self,
        model: &Model,
        hand_loads: &[(u64, f64)],
        rows: &mut Vec<Row>,
        alerts: &mut Vec<Alert>,
    ) -> Result<(), RneaError> {
        if self.stretch.is_empty() {
            return Ok(());
        }
        self.filtered.copy_from(&self.stretch);
        self.filter.process(&mut self.filtered);
        self.output_samples(model, self.output..self.stretch.len(), hand_loads, rows, alerts)?;
        let last = self.stretch.last().map_or(0, |(s, _)| s);
        alerts.extend(self.monitor.interrupt(last).copied());
        self.stretch.clear();
        self.output = 0;
        Ok(())
    }

    /// Runs the loads and the monitor on the measured samples `range` of the filtered
    /// window.
    fn output_samples(
        &mut self,
        model: &Model,
        range: std::ops::Range<usize>,
        hand_loads: &[(u64, f64)],
        rows: &mut Vec<Row>,
        alerts: &mut Vec<Alert>,
    ) -> Result<(), RneaError> {
        for k in range {
            let (sequence, time_ns, filled) = self.filtered.sample(k);
            if filled {
                continue;
            }
            self.filter.state_at(&self.filtered, k, &mut self.state);
            self.state.hand_load_kg = load_at(hand_loads, time_ns);
            let l5s1 = self.loads.process(model, &self.state, &mut self.data)?;
            alerts.extend(self.monitor.process(time_ns, sequence, l5s1.values()).copied());
            rows.push(Row {
                sequence,
                described: sequence,
                time_ns,
                flags: self.flags | self.kinematics.assumed_flag(),
                q: to_array(&self.state.q),
                hand_load_kg: self.state.hand_load_kg,
                base_acc_in_base: self.state.base.linear_acc_in_base.into(),
                named: to_array(&self.data.named),
                compression_n: l5s1.compression_n,
            });
        }
        Ok(())
    }
}

/// The hand load at sensor time `t_ns` from time-ordered changes (sensor time ns, kg),
/// kg.
fn load_at(loads: &[(u64, f64)], t_ns: u64) -> f64 {
    let i = loads.partition_point(|l| l.0 <= t_ns);
    if i == 0 {
        0.0
    } else {
        loads[i - 1].1
    }
}

#[cfg(test)]
mod tests {
    use super::load_at;

    #[test]
    fn the_hand_load_is_the_last_change_at_or_before_the_time() {
        let loads = [(100, 5.0), (200, 0.0), (300, 10.0)];
        assert_eq!(load_at(&loads, 99), 0.0);
        assert_eq!(load_at(&loads, 100), 5.0);
        assert_eq!(load_at(&loads, 250), 0.0);
        assert_eq!(load_at(&loads, 1_000), 10.0);
        assert_eq!(load_at(&[], 1_000), 0.0);
    }
}
