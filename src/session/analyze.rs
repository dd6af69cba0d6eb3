//! The whole pipeline over a session's frames, in-process, as fast as the machine
//! goes.
//!
//! - `--live`: the live pipeline, frame by frame, as `run` would.
//! - `--offline` (default): the whole recording is known, so the paper's filter runs
//!   zero-phase (6th-order Butterworth at 2.5 Hz, forward and backward) on the raw
//!   joint angles and the raw base signals; rates and accelerations are central
//!   differences; nothing is delayed.
//!
//! The results ([`super::outputs`] writes them) include the per-lift peaks (the
//! paper's table 7 quantities). A lift is an episode with a hand load above zero (from
//! the session's hand-load records), or without them, an episode of L5/S1 extension
//! above the lift level.

use std::time::Instant;

use anyhow::Result;
use ergostream_proto::{ImuFrame, TruthFrame, N_JOINT_VARIABLES, N_NAMED_OUTPUTS};
use nalgebra::Vector3;

use crate::dynamics::{rnea, Data, State};
use crate::ingest::FrameCheck;
use crate::model::Model;
use crate::pipeline::filter::{butterworth_sos, filtfilt};
use crate::pipeline::loads::L5S1Outputs;
use crate::pipeline::monitor::{Alert, Monitor};
use crate::pipeline::{base_from_foot, Outcome, PipelineConfig, SubjectPipeline};

/// One analysed frame.
#[derive(Debug, Clone)]
pub struct Row {
    pub sequence: u64,
    /// Sequence number of the frame whose instant the values describe (the filter's
    /// delay back from `sequence`).
    pub described: u64,
    /// Sensor time the values describe, ns.
    pub time_ns: u64,
    /// `ergostream_proto::flags` of the output (live analysis).
    pub flags: u32,
    pub q: [f64; N_JOINT_VARIABLES],
    pub hand_load_kg: f64,
    pub named: [f64; N_NAMED_OUTPUTS],
    pub compression_n: f64,
}

/// Peaks of one lift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lift {
    pub start_ns: u64,
    pub end_ns: u64,
    /// Largest |value| over the lift: extension, lateral flexion, twist (N m),
    /// compression (N).
    pub peaks: [f64; 4],
}

/// What an analysis found.
pub struct Analysis {
    pub rows: Vec<Row>,
    pub alerts: Vec<Alert>,
    pub lifts: Vec<Lift>,
    /// Frames through the pipeline per second of wall-clock time (excluding file
    /// reading and writing).
    pub frames_per_s: f64,
    pub skipped: u64,
    pub damage: Option<String>,
    /// Against the session's truth records, where it has them: RMSE of L5/S1
    /// extension, lateral flexion, twist (N m) and compression (N), the true peak
    /// extension, and the frames compared.
    pub truth_rmse: Option<([f64; 4], f64, usize)>,
}

/// RMSE of the rows against the truth of the instant they describe.
pub fn compare(model: &Model, rows: &[Row], truth: &[TruthFrame]) -> Result<Option<([f64; 4], f64, usize)>> {
    let l5s1 = L5S1Outputs::find(model)?;
    let by_sequence: ahash::AHashMap<u64, &TruthFrame> = truth.iter().map(|t| (t.sequence, t)).collect();
    let mut state = State::new(model);
    let mut data = Data::new(model);
    let (mut sq, mut n, mut peak) = ([0.0; 4], 0usize, 0.0f64);
    for r in rows {
        let Some(t) = by_sequence.get(&r.described) else {
            continue;
        };
        state.q.copy_from_slice(&t.q);
        state.qd.copy_from_slice(&t.qd);
        state.qdd.copy_from_slice(&t.qdd);
        state.base.linear_acc_in_frame0 = t.base_acc_frame0.into();
        state.hand_load_kg = t.hand_load_kg;
        rnea(model, &mut data, &state)?;
        let m = l5s1.moments(&data);
        let want = [m[0], m[1], m[2], l5s1.compression(&data)];
        let got = [
            r.named[l5s1.moments[0]],
            r.named[l5s1.moments[1]],
            r.named[l5s1.moments[2]],
            r.compression_n,
        ];
        for i in 0..4 {
            sq[i] += (got[i] - want[i]).powi(2);
        }
        peak = peak.max(want[0]);
        n += 1;
    }
    Ok((n > 0).then(|| (sq.map(|s| (s / n as f64).sqrt()), peak, n)))
}

/// The raw (unfiltered) series of one contiguous stretch of a session, uniformly
/// sampled: frames lost in short gaps are filled by linear interpolation.
struct Segment {
    /// (sequence, sensor time ns, filled in)
    t: Vec<(u64, u64, bool)>,
    q: Vec<Vec<f64>>,
    base: Vec<Vec<f64>>,
}

impl Segment {
    /// Room for `frames` frames of `nv` joint variables, so no series grows by copying.
    fn with_capacity(nv: usize, frames: usize) -> Self {
        let series = |n: usize| (0..n).map(|_| Vec::with_capacity(frames)).collect();
        Segment {
            t: Vec::with_capacity(frames),
            q: series(nv),
            base: series(6),
        }
    }

    fn clear(&mut self) {
        self.t.clear();
        self.q.iter_mut().chain(self.base.iter_mut()).for_each(Vec::clear);
    }
}

/// Longest gap (frames) an offline segment bridges; longer gaps and source restarts
/// start a new segment.
pub const MAX_INTERPOLATED_GAP: u64 = 100;

/// The hand load at sensor time `t` from time-ordered changes, kg.
fn load_at(loads: &[(u64, f64)], t: u64) -> f64 {
    let i = loads.partition_point(|l| l.0 <= t);
    if i == 0 {
        0.0
    } else {
        loads[i - 1].1
    }
}

struct Offline<'a> {
    model: &'a Model,
    l5s1: L5S1Outputs,
    sos: Vec<crate::pipeline::filter::Section>,
    rate_hz: f64,
    foot: Vector3<f64>,
    state: State,
    data: Data,
    monitor: Monitor,
}

impl Offline<'_> {
    /// Filters a segment zero-phase and runs Newton–Euler on every real frame of it.
    fn run(
        &mut self,
        seg: &mut Segment,
        loads: &[(u64, f64)],
        rows: &mut Vec<Row>,
        alerts: &mut Vec<Alert>,
    ) -> Result<()> {
        let n = seg.t.len();
        if n == 0 {
            return Ok(());
        }
        filtfilt(&self.sos, &mut seg.q);
        filtfilt(&self.sos, &mut seg.base);
        let dt = 1.0 / self.rate_hz;
        let d = |s: &[f64], k: usize| -> (f64, f64) {
            if n < 3 {
                return (0.0, 0.0);
            }
            let k = k.clamp(1, n - 2);
            (
                (s[k + 1] - s[k - 1]) / (2.0 * dt),
                (s[k + 1] - 2.0 * s[k] + s[k - 1]) / (dt * dt),
            )
        };
        for k in 0..n {
            let (sequence, t, filled) = seg.t[k];
            if filled {
                continue;
            }
            for (v, series) in seg.q.iter().enumerate() {
                self.state.q[v] = series[k];
                (self.state.qd[v], self.state.qdd[v]) = d(series, k);
            }
            let b = |i: usize| seg.base[i][k];
            let wd = Vector3::new(d(&seg.base[3], k).0, d(&seg.base[4], k).0, d(&seg.base[5], k).0);
            self.state.base = base_from_foot(
                Vector3::new(b(0), b(1), b(2)),
                Vector3::new(b(3), b(4), b(5)),
                wd,
                self.foot,
            );
            self.state.hand_load_kg = load_at(loads, t);
            rnea(self.model, &mut self.data, &self.state)?;
            let m = self.l5s1.moments(&self.data);
            let c = self.l5s1.compression(&self.data);
            alerts.extend(self.monitor.push(t, sequence, [m[0], m[1], m[2], c]).copied());
            rows.push(Row {
                sequence,
                described: sequence,
                time_ns: t,
                flags: 0,
                q: to_array(&self.state.q),
                hand_load_kg: self.state.hand_load_kg,
                named: to_array(&self.data.named),
                compression_n: c,
            });
        }
        let last = seg.t.last().map_or(0, |t| t.0);
        alerts.extend(self.monitor.interrupt(last).copied());
        seg.clear();
        Ok(())
    }
}

/// Runs the analysis of the frames of a session recorded at `config.rate_hz` (with
/// `offline`, `config.filter` is not used).
pub fn analyze(
    model: &Model,
    frames: &[ImuFrame],
    loads: &[(u64, f64)],
    config: PipelineConfig,
    offline: bool,
) -> Result<Analysis> {
    let l5s1 = L5S1Outputs::find(model)?;
    let rate_hz = config.rate_hz;
    let mut pipeline = SubjectPipeline::new(model, config)?;
    if offline {
        pipeline = pipeline.raw_only();
    }
    let mut check = FrameCheck::default();
    let mut rows = Vec::with_capacity(frames.len());
    let mut alerts = Vec::new();
    let mut skipped = 0;
    let mut next_load = 0;
    let mut offline_stage = Offline {
        model,
        l5s1,
        sos: butterworth_sos(6, 2.5, rate_hz)?,
        rate_hz,
        foot: pipeline.foot_sensor_in_frame0(),
        state: State::new(model),
        data: Data::new(model),
        monitor: Monitor::new(config.limits),
    };
    let mut seg = Segment::with_capacity(model.nv(), if offline { frames.len() } else { 0 });
    let delay_frames = (pipeline.delay_ns as f64 * 1e-9 * rate_hz).round() as u64;
    let started = Instant::now();
    for f in frames {
        while next_load < loads.len() && loads[next_load].0 <= f.timestamp_ns {
            pipeline.set_hand_load(loads[next_load].0, loads[next_load].1);
            next_load += 1;
        }
        if f.sequence == 0 {
            check.source_reset();
            pipeline.source_reset();
            alerts.extend(pipeline.alerts().copied());
        }
        if check.check(f).is_err() {
            skipped += 1;
            continue;
        }
        match pipeline.process(model, f)? {
            Outcome::WaitingForNPose(..) | Outcome::Calibrated { .. } => continue,
            _ => {}
        }
        if !offline {
            alerts.extend(pipeline.alerts().copied());
            rows.push(Row {
                sequence: f.sequence,
                described: f.sequence.saturating_sub(delay_frames),
                time_ns: pipeline.estimate_time_ns,
                flags: pipeline.flags,
                q: to_array(&pipeline.state.q),
                hand_load_kg: pipeline.state.hand_load_kg,
                named: to_array(&pipeline.data.named),
                compression_n: pipeline.compression_n,
            });
            continue;
        }
        // Offline: extend the segment, interpolating short gaps; a restart or a long
        // gap closes it.
        if let Some(&(prev_seq, prev_t, _)) = seg.t.last() {
            let gap = f.sequence.checked_sub(prev_seq.saturating_add(1));
            match gap {
                Some(g) if g <= MAX_INTERPOLATED_GAP => {
                    let prev_q: Vec<f64> = seg.q.iter().map(|s| s[s.len() - 1]).collect();
                    let prev_b: Vec<f64> = seg.base.iter().map(|s| s[s.len() - 1]).collect();
                    let base_now = pipeline.base_raw();
                    for k in 1..=g {
                        let u = k as f64 / (g + 1) as f64;
                        let t = prev_t + ((f.timestamp_ns.saturating_sub(prev_t)) as f64 * u) as u64;
                        seg.t.push((prev_seq + k, t, true));
                        for ((s, a), b) in seg.q.iter_mut().zip(&prev_q).zip(&pipeline.q_raw) {
                            s.push(a + (b - a) * u);
                        }
                        for ((s, a), b) in seg.base.iter_mut().zip(&prev_b).zip(base_now) {
                            s.push(a + (b - a) * u);
                        }
                    }
                }
                _ => offline_stage.run(&mut seg, loads, &mut rows, &mut alerts)?,
            }
        }
        seg.t.push((f.sequence, f.timestamp_ns, false));
        for (s, v) in seg.q.iter_mut().zip(&pipeline.q_raw) {
            s.push(*v);
        }
        for (s, v) in seg.base.iter_mut().zip(pipeline.base_raw()) {
            s.push(v);
        }
    }
    if offline {
        offline_stage.run(&mut seg, loads, &mut rows, &mut alerts)?;
    } else {
        // Alerts still running when the session ends end with it.
        pipeline.source_reset();
        alerts.extend(pipeline.alerts().copied());
    }
    let elapsed = started.elapsed().as_secs_f64();
    let lifts = lifts(&rows, loads, &l5s1, config.limits.lift_extension_nm);
    Ok(Analysis {
        frames_per_s: frames.len() as f64 / elapsed.max(1e-9),
        rows,
        alerts,
        lifts,
        skipped,
        damage: None,
        truth_rmse: None,
    })
}

/// The pipeline checked the model's sizes against the wire format's.
fn to_array<const N: usize>(v: &[f64]) -> [f64; N] {
    std::array::from_fn(|i| v[i])
}

/// Longest break in the data a lift spans, ns.
const LIFT_BREAK_NS: u64 = 1_000_000_000;

/// Lifts: hand-load episodes if the session has them, else extension episodes.
fn lifts(rows: &[Row], loads: &[(u64, f64)], l5s1: &L5S1Outputs, lift_nm: f64) -> Vec<Lift> {
    let has_loads = loads.iter().any(|l| l.1 > 0.0);
    let mut out = Vec::new();
    let mut current: Option<Lift> = None;
    for r in rows
        .iter()
        .filter(|r| r.flags & ergostream_proto::flags::WARMING_UP == 0)
    {
        // A lift does not span a break in the data.
        if let Some(l) = current.filter(|l| r.time_ns > l.end_ns + LIFT_BREAK_NS) {
            out.push(l);
            current = None;
        }
        let ext = r.named[l5s1.moments[0]];
        let on = if has_loads {
            r.hand_load_kg > 0.0
        } else if current.is_some() {
            ext >= 0.5 * lift_nm
        } else {
            ext >= lift_nm
        };
        match (&mut current, on) {
            (None, true) => {
                current = Some(Lift {
                    start_ns: r.time_ns,
                    end_ns: r.time_ns,
                    peaks: [0.0; 4],
                })
            }
            (Some(l), false) => {
                out.push(*l);
                current = None;
            }
            _ => {}
        }
        if let Some(l) = &mut current {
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
    out.extend(current);
    out
}
