//! `ergostream evaluate`: the simulator and the pipeline in one process, frame by
//! frame, against the simulator's ground truth.
//!
//! Filtered outputs describe the instant `delay` before their frame; they are compared
//! with the truth of the frame `round(delay / period)` earlier. Raw (unfiltered) joint
//! angles are compared with the truth of their own frame. Alert onset is the sensor
//! time of the frame that raised the alert minus the time the true value first reached
//! the level. The truth is the right-foot root's; `--root pelvis` runs the pipeline
//! from the pelvis against it (the upper body's loads do not depend on the root).

use ergostream_proto::N_JOINT_VARIABLES;
use serde::Serialize;

use crate::dynamics::{Data, RneaError};
use crate::ingest::FrameCheck;
use crate::model::layout::SensorLayout;
use crate::model::spec::BodySpec;
use crate::pipeline::calibrate::LayoutSource;
use crate::pipeline::ergonomics::{Ergonomics, ErgonomicsError, HandGeometry, LiftScore};
use crate::pipeline::heading::HeadingMode;
use crate::pipeline::loads::{MissingOutput, TruthLoads};
use crate::pipeline::monitor::{Limits, Monitor, Phase, Quantity};
use crate::pipeline::{FilterChoice, Outcome, PipelineConfig, PipelineError, Root, SubjectPipeline};
use crate::sim::publish::{SimConfig, SimError, Simulation};
use crate::sim::suit::{HeadingErrors, Noise};

/// What to evaluate.
#[derive(Debug, Clone)]
pub struct EvaluateConfig {
    /// Movement (see [`crate::sim::tasks::ALL_TASKS`]).
    pub task: String,
    pub noise: Noise,
    pub filter: FilterChoice,
    /// Where the pipeline's Newton–Euler pass starts.
    pub root: Root,
    /// Repetitions of the task.
    pub repetitions: u32,
    pub seed: u64,
    /// Mass carried in the lifting tasks, kg.
    pub load_kg: f64,
    pub body: BodySpec,
    /// The sensors the simulated suit wears (the others are left out of its frames;
    /// the truth moves every joint).
    pub layout: SensorLayout,
    /// Per-sensor heading errors of the simulated suit.
    pub heading_errors: HeadingErrors,
    /// How the pipeline takes the sensors' headings.
    pub headings: HeadingMode,
}

/// Why an evaluation could not run.
#[derive(Debug, thiserror::Error)]
pub enum EvaluateError {
    #[error("setting up the simulation")]
    Simulation(#[from] SimError),
    #[error("setting up the pipeline")]
    Pipeline(#[from] PipelineError),
    #[error("the model")]
    Model(#[from] MissingOutput),
    #[error("inverse dynamics")]
    Dynamics(#[from] RneaError),
    #[error("the ergonomic scores")]
    Ergonomics(#[from] ErgonomicsError),
}

#[derive(Debug, Clone, Serialize)]
pub struct AxisError {
    pub name: String,
    pub rmse: f64,
    pub peak_error: f64,
    pub true_peak: f64,
    pub estimated_peak: f64,
    /// Most negative values (for lateral flexion and twist, the other side).
    pub true_min: f64,
    pub estimated_min: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub task: String,
    pub filter: String,
    /// `right-foot` or `pelvis`.
    pub root: String,
    pub noise: String,
    /// The suit's sensor layout: its name, or its sensors separated by commas.
    pub layout: String,
    /// Joints the layout has no sensor for (held at the N-pose).
    pub assumed_joints: Vec<String>,
    pub frames: u64,
    pub filter_delay_ms: f64,
    /// Largest |raw angle - truth| over the sensed joints and all frames, rad.
    pub raw_angle_max_error_rad: f64,
    /// Filtered angle RMSE per named joint, assumed ones included, rad.
    pub joint_angle_rmse_rad: Vec<(String, f64)>,
    pub l5s1: Vec<AxisError>,
    /// Extension RMSE as a fraction of the true peak extension (none when the true
    /// peak is below 1 N m).
    pub extension_rmse_fraction: Option<f64>,
    pub alerts_true: usize,
    pub alerts_raised: usize,
    /// Onset delay of each true alert that was raised, ms.
    pub alert_onset_ms: Vec<f64>,
    pub calibration_heading_error_deg: f64,
    /// `shared` or `motion`.
    pub headings: String,
    /// Each sensor's heading relative to the pelvis sensor's at the last frame (with
    /// `--headings shared` the estimate is zero).
    pub relative_headings: Vec<SensorHeading>,
    /// The lifts scored by the NIOSH equation.
    pub lifts: Vec<LiftReport>,
}

/// NIOSH geometry of one end of a lift, cm and degrees.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct LiftEnd {
    pub h_cm: f64,
    pub v_cm: f64,
    pub a_deg: f64,
}

impl From<HandGeometry> for LiftEnd {
    fn from(g: HandGeometry) -> Self {
        LiftEnd {
            h_cm: g.h_m * 100.0,
            v_cm: g.v_m * 100.0,
            a_deg: g.a_deg,
        }
    }
}

/// A lift the pipeline scored, with the same geometry of the true kinematics at the
/// same instants.
#[derive(Debug, Clone, Serialize)]
pub struct LiftReport {
    /// Movement time of the origin and the destination, s.
    pub start_s: f64,
    pub end_s: f64,
    pub load_kg: f64,
    pub frequency_per_min: f64,
    pub origin: LiftEnd,
    pub destination: LiftEnd,
    pub true_origin: LiftEnd,
    pub true_destination: LiftEnd,
    /// RWL (kg) and LI at the origin and the destination; LI `None` beyond the
    /// equation's range (a multiplier 0).
    pub rwl_origin_kg: f64,
    pub rwl_destination_kg: f64,
    pub li_origin: Option<f64>,
    pub li_destination: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SensorHeading {
    pub sensor: String,
    pub true_deg: f64,
    pub estimated_deg: f64,
}

struct Series {
    sq: f64,
    n: f64,
    peak_err: f64,
    true_max: f64,
    est_max: f64,
    true_min: f64,
    est_min: f64,
}

impl Series {
    fn new() -> Self {
        Series {
            sq: 0.0,
            n: 0.0,
            peak_err: 0.0,
            true_max: f64::MIN,
            est_max: f64::MIN,
            true_min: f64::MAX,
            est_min: f64::MAX,
        }
    }
    fn add(&mut self, est: f64, truth: f64) {
        let e = est - truth;
        self.sq += e * e;
        self.n += 1.0;
        self.peak_err = self.peak_err.max(e.abs());
        self.true_max = self.true_max.max(truth);
        self.est_max = self.est_max.max(est);
        self.true_min = self.true_min.min(truth);
        self.est_min = self.est_min.min(est);
    }
    fn rmse(&self) -> f64 {
        (self.sq / self.n.max(1.0)).sqrt()
    }
}

/// Each worn sensor's true heading relative to the pelvis sensor's after `frames`
/// frames and the pipeline's estimate, deg.
fn relative_headings(session: &Simulation, pipeline: &SubjectPipeline, frames: u64) -> Vec<SensorHeading> {
    use ergostream_proto::SensorSite;
    let suit = &session.workers[0].suit;
    let t_s = frames.saturating_sub(1) as f64 * 0.01;
    let pelvis = suit.heading_error(SensorSite::Waist, t_s);
    let wrap = |a: f64| a.sin().atan2(a.cos()).to_degrees();
    pipeline
        .kinematics
        .layout()
        .sites()
        .map(|site| SensorHeading {
            sensor: site.name().into(),
            true_deg: wrap(suit.heading_error(site, t_s) - pelvis),
            estimated_deg: wrap(pipeline.headings.now_rad[site as usize]),
        })
        .collect()
}

pub fn evaluate(config: &EvaluateConfig) -> Result<Report, EvaluateError> {
    let filter = config.filter;
    let sim_config = SimConfig {
        layout: config.layout,
        headings: config.heading_errors,
        ..SimConfig::offline(&config.task, config.noise, config.seed, config.body.clone())
    };
    let mut session = Simulation::new(&sim_config)?;
    for l in &mut session.movement.loads {
        l.2 = config.load_kg;
    }
    let model = session.model.clone();
    let pipeline_config = PipelineConfig {
        filter,
        root: config.root,
        layout: LayoutSource::Declared(config.layout),
        headings: config.headings,
        ..PipelineConfig::default()
    };
    let mut pipeline = SubjectPipeline::new(&model, pipeline_config)?;
    let mut data = Data::new(&model);
    let assumed: Vec<usize> = pipeline.kinematics.assumed_variables().collect();
    let delay_frames = (pipeline.delay_ns as f64 * 1e-9 * 100.0).round() as usize;
    let frames =
        (session.movement.duration_s() * 100.0).round() as u64 * u64::from(config.repetitions.max(1));
    // Truth history: q and L5/S1 values per frame.
    let mut truth_q: Vec<[f64; N_JOINT_VARIABLES]> = Vec::with_capacity(frames as usize);
    let mut truth_base: Vec<[f64; 3]> = Vec::with_capacity(frames as usize);
    let mut scored_lifts: Vec<LiftScore> = Vec::new();
    let mut truth_l5s1: Vec<[f64; 4]> = Vec::with_capacity(frames as usize);
    let mut truth_loads = TruthLoads::new(&model)?;
    let mut truth_monitor = Monitor::new(Limits {
        min_duration_s: 0.0,
        hysteresis: 0.0,
        ..pipeline_config.limits
    });
    let mut true_onsets: Vec<(u64, Quantity, u32)> = Vec::new();
    let mut raised: Vec<(u64, Quantity, u32)> = Vec::new();
    let mut check = FrameCheck::default();
    let mut raw_max = 0.0f64;
    let mut joint_series: Vec<Series> = model.joints.iter().map(|_| Series::new()).collect();
    let mut axes: Vec<Series> = (0..4).map(|_| Series::new()).collect();
    let mut heading_error = f64::NAN;
    let true_heading = {
        let w = session.workers[0].suit.world_from_frame0;
        let fwd = w * nalgebra::Vector3::z();
        fwd.y.atan2(fwd.x)
    };
    let period_ns = 10_000_000u64;
    let mut fed_load = 0.0;
    for k in 0..frames {
        let t_ns = 1_000_000_000 + k * period_ns;
        let (frame, truth) = session.step(0, k, t_ns)?;
        let truth = *truth;
        let tv = truth_loads.process(&model, &truth)?.values();
        truth_q.push(truth.q);
        truth_base.push(truth.base_acc_frame0);
        truth_l5s1.push(tv);
        for a in truth_monitor.process(truth.timestamp_ns, k, tv) {
            if a.phase == Phase::Start {
                true_onsets.push((a.start_ns, a.quantity, a.severity as u32));
            }
        }
        // The true load reaches the pipeline as a scale would report it: on change.
        if truth.hand_load_kg != fed_load {
            fed_load = truth.hand_load_kg;
            pipeline.set_hand_load(t_ns, fed_load);
        }
        let Some(frame) = frame else { continue };
        if check.check(&frame).is_err() {
            continue;
        }
        match pipeline.process(&model, &frame, &mut data)? {
            Outcome::Calibrated { heading_rad } => {
                heading_error = (heading_rad - true_heading)
                    .sin()
                    .atan2((heading_rad - true_heading).cos())
                    .to_degrees();
            }
            Outcome::WaitingForNPose(..) => {}
            Outcome::Output
            | Outcome::Recalibrated { .. }
            | Outcome::RecalibrationRefused { .. }
            | Outcome::SourceChecked(..) => {
                for (v, (a, b)) in pipeline.raw.q.iter().zip(&truth.q).enumerate() {
                    if !assumed.contains(&v) {
                        raw_max = raw_max.max((a - b).abs());
                    }
                }
                if pipeline.flags & ergostream_proto::flags::WARMING_UP != 0 || (k as usize) < delay_frames {
                    continue;
                }
                let j = k as usize - delay_frames;
                for (s, joint) in joint_series.iter_mut().zip(&model.joints) {
                    for &f in &joint.frames {
                        if let Some(v) = model.q_index_of_frame(f) {
                            s.add(pipeline.state.q[v], truth_q[j][v]);
                        }
                    }
                }
                let est = [
                    data.named[0],
                    data.named[1],
                    data.named[2],
                    pipeline.compression_n,
                ];
                for (s, (e, t)) in axes.iter_mut().zip(est.iter().zip(&truth_l5s1[j])) {
                    s.add(*e, *t);
                }
                scored_lifts.extend(pipeline.ergonomics.lift_score);
                for a in pipeline.alerts() {
                    if a.phase == Phase::Start && a.quantity.is_l5s1() {
                        raised.push((frame.timestamp_ns, a.quantity, a.severity as u32));
                    }
                }
            }
        }
    }
    // Match each true onset with the first raised alert of its kind after it.
    let mut onset_ms = Vec::new();
    let mut used = vec![false; raised.len()];
    for (t, q, s) in &true_onsets {
        if let Some((i, r)) = raised
            .iter()
            .enumerate()
            .find(|(i, r)| !used[*i] && r.1 == *q && r.2 == *s && r.0 + 200_000_000 >= *t)
        {
            used[i] = true;
            onset_ms.push((r.0 as f64 - *t as f64) * 1e-6);
        }
    }
    let names = ["extension", "lateral_flexion", "twist", "compression"];
    let l5 = axes
        .iter()
        .zip(names)
        .map(|(s, n)| AxisError {
            name: n.into(),
            rmse: s.rmse(),
            peak_error: s.peak_err,
            true_peak: s.true_max,
            estimated_peak: s.est_max,
            true_min: s.true_min,
            estimated_min: s.est_min,
        })
        .collect::<Vec<_>>();
    // The true geometry: the same measurement of the simulator's angles and base motion
    // (frame k at sensor time 1 s + k periods; the frames of a lift's ends are in the
    // history).
    let mut true_stage = Ergonomics::new(
        &model,
        config.root,
        pipeline_config.ergonomics,
        pipeline_config.limits,
    )?;
    let mut true_geometry = |t_ns: u64| -> LiftEnd {
        let k = ((t_ns.saturating_sub(1_000_000_000)) / period_ns) as usize;
        let k = k.min(truth_q.len().saturating_sub(1));
        true_stage
            .hand_geometry(&model, &truth_q[k], &truth_base[k].into())
            .into()
    };
    let lifts = scored_lifts
        .iter()
        .map(|l| LiftReport {
            start_s: (l.start_ns as f64 - 1e9) * 1e-9,
            end_s: (l.end_ns as f64 - 1e9) * 1e-9,
            load_kg: l.load_kg,
            frequency_per_min: l.frequency_per_min,
            origin: l.origin.into(),
            destination: l.destination.into(),
            true_origin: true_geometry(l.start_ns),
            true_destination: true_geometry(l.end_ns),
            rwl_origin_kg: l.result.origin.rwl,
            rwl_destination_kg: l.result.destination.rwl,
            li_origin: l.result.origin.li,
            li_destination: l.result.destination.li,
        })
        .collect();
    Ok(Report {
        lifts,
        task: config.task.clone(),
        filter: filter.name.into(),
        root: config.root.name().into(),
        noise: format!("{:?}", config.noise).to_lowercase(),
        layout: config.layout.label(),
        assumed_joints: pipeline.assumed_joints(&model),
        frames,
        filter_delay_ms: pipeline.delay_ns as f64 * 1e-6,
        raw_angle_max_error_rad: raw_max,
        joint_angle_rmse_rad: model
            .joints
            .iter()
            .zip(&joint_series)
            .map(|(j, s)| (j.name.clone(), s.rmse()))
            .collect(),
        extension_rmse_fraction: (l5[0].true_peak >= 1.0).then(|| l5[0].rmse / l5[0].true_peak),
        l5s1: l5,
        alerts_true: true_onsets.len(),
        alerts_raised: raised.len(),
        alert_onset_ms: onset_ms,
        calibration_heading_error_deg: heading_error,
        headings: config.headings.name().into(),
        relative_headings: relative_headings(&session, &pipeline, frames),
    })
}
