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

use ergostream_proto::{ImuFrame, TruthFrame};

use crate::dynamics::RneaError;
use crate::model::Model;
use crate::pipeline::loads::{L5S1Outputs, MissingOutput, TruthLoads};
use crate::pipeline::monitor::Alert;
use crate::pipeline::recording::{Filtering, RecordingError};
use crate::pipeline::{PipelineConfig, PipelineError};

pub use crate::pipeline::recording::Row;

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

/// Why rows cannot be compared with truth.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error("the model")]
    Model(#[from] MissingOutput),
    #[error("inverse dynamics of the truth")]
    Dynamics(#[from] RneaError),
}

/// RMSE of the rows against the truth of the instant they describe.
pub fn compare(
    model: &Model,
    rows: &[Row],
    truth: &[TruthFrame],
) -> Result<Option<([f64; 4], f64, usize)>, CompareError> {
    let l5s1 = L5S1Outputs::find(model)?;
    let mut truth_loads = TruthLoads::new(model)?;
    let by_sequence: ahash::AHashMap<u64, &TruthFrame> = truth.iter().map(|t| (t.sequence, t)).collect();
    let (mut sq, mut n, mut peak) = ([0.0; 4], 0usize, 0.0f64);
    for r in rows {
        let Some(t) = by_sequence.get(&r.described) else {
            continue;
        };
        let want = truth_loads.process(model, t)?.values();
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

/// Runs the analysis of the frames of a session recorded at `config.rate_hz`: the live
/// assembly, or with `offline` the zero-phase one (`config.filter` is then not used).
pub fn analyze(
    model: &Model,
    frames: &[ImuFrame],
    loads: &[(u64, f64)],
    config: PipelineConfig,
    offline: bool,
) -> Result<Analysis, RecordingError> {
    let l5s1 = L5S1Outputs::find(model).map_err(PipelineError::from)?;
    let filtering = if offline {
        Filtering::ZeroPhase
    } else {
        Filtering::Live
    };
    let started = Instant::now();
    let recording = crate::pipeline::recording::run(model, frames, loads, config, filtering)?;
    let elapsed = started.elapsed().as_secs_f64();
    let lifts = lifts(&recording.rows, loads, &l5s1, config.limits.lift_extension_nm);
    Ok(Analysis {
        frames_per_s: frames.len() as f64 / elapsed.max(1e-9),
        rows: recording.rows,
        alerts: recording.alerts,
        lifts,
        skipped: recording.skipped,
        damage: None,
        truth_rmse: None,
    })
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
