//! The pipeline's outputs as wire messages (`proto`), copied without allocation.

use ergostream_proto::{
    AlertEvent, ImuFrame, JointFrame, LiftEvent, LoadFrame, NioshEnd, ScoreFrame, NAMED_ANGLES, NOT_MEASURED,
    N_FRAMES, N_NAMED_ANGLES,
};

use crate::pipeline::ergonomics::{HandGeometry, LiftScore, ScoreSample};
use crate::scores::niosh::{Coupling, End, EndResult, WorkDuration};
use crate::scores::Side;

use crate::dynamics::Data;
use crate::model::Model;
use crate::pipeline::monitor::{Alert, Phase};
use crate::pipeline::SubjectPipeline;

/// Why a model's outputs do not fit the wire frames.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    #[error("the model has {0} named angles; the wire format carries {N_NAMED_ANGLES} (JointFrame.named)")]
    Angles(usize),
    #[error("the model's named angle {index} is `{found}`; the wire format carries `{expected}` there (JointFrame.named)")]
    AngleName {
        index: usize,
        found: String,
        expected: &'static str,
    },
}

/// Checks that `model`'s named angles are [`NAMED_ANGLES`], in order (the pipeline
/// checks the rest of the wire sizes).
pub fn check_model(model: &Model) -> Result<(), WireError> {
    if model.angles.len() != N_NAMED_ANGLES {
        return Err(WireError::Angles(model.angles.len()));
    }
    match model
        .angles
        .iter()
        .zip(NAMED_ANGLES)
        .enumerate()
        .find(|(_, (a, n))| a.name != *n)
    {
        Some((index, (a, expected))) => Err(WireError::AngleName {
            index,
            found: a.name.clone(),
            expected,
        }),
        None => Ok(()),
    }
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

fn score_u8(v: Option<u8>) -> u8 {
    v.unwrap_or(NOT_MEASURED)
}

/// The wire form of a score sample; `flags` those of the output it was computed with.
pub fn score_frame(subject: u32, flags: u32, s: &ScoreSample) -> ScoreFrame {
    let (r, b, t) = (&s.rula, &s.reba, &s.time_at_level);
    let side = |s: Option<Side>| s.map_or(NOT_MEASURED, |s| s as u8);
    ScoreFrame {
        sequence: s.sequence,
        estimate_time_ns: s.time_ns,
        subject_id: subject,
        flags,
        rula: score_u8(r.grand),
        rula_action_level: score_u8(r.action_level),
        rula_side: side(r.side),
        rula_both_sides: u8::from(r.both_sides),
        rula_upper_arm: r.arms.map(|a| score_u8(a.upper_arm)),
        rula_lower_arm: r.arms.map(|a| score_u8(a.lower_arm)),
        rula_wrist: r.arms.map(|a| score_u8(a.wrist)),
        rula_wrist_twist: r.arms.map(|a| score_u8(a.wrist_twist)),
        rula_neck: score_u8(r.neck),
        rula_trunk: score_u8(r.trunk),
        rula_legs: score_u8(r.legs),
        rula_muscle_use: r.muscle_use,
        rula_force_load: r.force_load,
        reba: score_u8(b.reba),
        reba_action_level: score_u8(b.risk.map(|r| r.action_level())),
        reba_side: side(b.side),
        reba_both_sides: u8::from(b.both_sides),
        reba_trunk: score_u8(b.trunk),
        reba_neck: score_u8(b.neck),
        reba_legs: score_u8(b.legs),
        reba_upper_arm: b.arms.map(|a| score_u8(a.upper_arm)),
        reba_lower_arm: b.arms.map(|a| score_u8(a.lower_arm)),
        reba_wrist: b.arms.map(|a| score_u8(a.wrist)),
        reba_load_force: b.load_force,
        reba_coupling: s.reba_coupling,
        reba_activity: b.activity,
        reserved: [0; 7],
        trunk_flexion_deg: s.trunk_flexion_deg,
        rula_seconds_at_level: t.rula_s,
        rula_not_measured_s: t.rula_not_measured_s,
        reba_seconds_at_level: t.reba_s,
        reba_not_measured_s: t.reba_not_measured_s,
    }
}

/// The wire form of a scored lift.
pub fn lift_event(subject: u32, l: &LiftScore) -> LiftEvent {
    let end = |g: &HandGeometry, e: &EndResult| NioshEnd {
        h_cm: g.h_m * 100.0,
        v_cm: g.v_m * 100.0,
        a_deg: g.a_deg,
        hm: e.multipliers.hm,
        vm: e.multipliers.vm,
        dm: e.multipliers.dm,
        am: e.multipliers.am,
        fm: e.multipliers.fm,
        cm: e.multipliers.cm,
        rwl_kg: e.rwl,
        li: e.li.unwrap_or(f64::NAN),
    };
    let r = &l.result;
    LiftEvent {
        sequence: l.sequence,
        start_ns: l.start_ns,
        end_ns: l.end_ns,
        subject_id: subject,
        flags: u32::from(r.origin.flags.0) | (u32::from(r.destination.flags.0) << 16),
        coupling: match l.coupling {
            Coupling::Good => 0,
            Coupling::Fair => 1,
            Coupling::Poor => 2,
        },
        work_duration: match l.work_duration {
            WorkDuration::UpTo1Hour => 0,
            WorkDuration::UpTo2Hours => 1,
            WorkDuration::UpTo8Hours => 2,
        },
        governing: u32::from(r.governing == End::Destination),
        reserved: 0,
        load_kg: l.load_kg,
        frequency_per_min: l.frequency_per_min,
        travel_cm: r.d,
        origin: end(&l.origin, &r.origin),
        destination: end(&l.destination, &r.destination),
    }
}

/// Copies the pipeline's last output (`data`: the Newton–Euler results its last
/// [`SubjectPipeline::process`] wrote) into the wire frames, with `model`'s named angles
/// ([`check_model`]) gathered from `q` (no allocation).
pub fn fill_outputs(
    model: &Model,
    p: &SubjectPipeline,
    data: &Data,
    frame: &ImuFrame,
    joints: &mut JointFrame,
    loads: &mut LoadFrame,
) {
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
    joints.base_acc_frame0 = p.state.base.linear_acc_in_base.into();
    joints.base_angular_vel_frame0 = p.state.base.angular_vel_in_base.into();
    joints.base_angular_acc_frame0 = p.state.base.angular_acc_in_base.into();
    model.named_angles(&p.state.q, &mut joints.named);
    loads.sequence = frame.sequence;
    loads.timestamp_ns = frame.timestamp_ns;
    loads.estimate_time_ns = p.estimate_time_ns;
    loads.delay_ns = p.delay_ns;
    loads.subject_id = frame.subject_id;
    loads.flags = p.flags;
    loads.hand_load_kg = p.state.hand_load_kg;
    loads.l5s1_compression_n = p.compression_n;
    loads.named.copy_from_slice(&data.named);
    loads.tau.copy_from_slice(&data.tau);
    for i in 0..N_FRAMES.min(data.force.len()) {
        loads.force_frame[i] = data.force[i].into();
        loads.moment_frame[i] = data.moment[i].into();
    }
}
