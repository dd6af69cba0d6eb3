//! One-line human descriptions of wire messages, for logs and consoles.

use ergostream_proto::{AlertEvent, LiftEvent, LoadFrame, ScoreFrame, NOT_MEASURED};

use crate::pipeline::monitor::Quantity;

/// Target of the service's log lines that report alerts: a console that prints the
/// alerts itself turns it off (`ergostream::alerts=off`).
pub const ALERT_LOG_TARGET: &str = "ergostream::alerts";

/// One-line description of an alert event (console and log), times in s of the
/// service's clock.
pub fn describe_alert(a: &AlertEvent) -> String {
    describe_alert_from(a, 0)
}

/// [`describe_alert`] with times in s from `origin_ns` (the session's start).
pub fn describe_alert_from(a: &AlertEvent, origin_ns: u64) -> String {
    let severity = if a.severity == 2 { "CRITICAL" } else { "warning" };
    let subject = a.subject_id;
    let Some(&q) = Quantity::ALL.get(a.quantity as usize) else {
        return format!(
            "subject {subject}: {severity} alert on unknown quantity {}",
            a.quantity
        );
    };
    let (title, unit) = (q.title(), q.unit());
    let t0 = seconds_from(a.start_ns, origin_ns);
    match (q, a.phase) {
        // A lift's index is judged once, when the lift ends: one line for the pair.
        (Quantity::LiftingIndex, 1) if !a.peak.is_finite() => format!(
            "subject {subject}: {severity} lift at {t0:.3} s beyond the NIOSH equation's range (RWL 0)"
        ),
        (Quantity::LiftingIndex, 1) => format!(
            "subject {subject}: {severity} lifting index {:.2} above {:.1} for the lift at {t0:.3} s",
            a.peak, a.level
        ),
        (Quantity::LiftingIndex, _) if !a.peak.is_finite() => format!(
            "subject {subject}: {severity} lift beyond the NIOSH equation's range ended after {:.2} s",
            a.duration_s
        ),
        (Quantity::LiftingIndex, _) => format!(
            "subject {subject}: {severity} lift with lifting index {:.2} ended after {:.2} s",
            a.peak, a.duration_s
        ),
        (Quantity::Rula | Quantity::Reba, 1) => format!(
            "subject {subject}: {severity} {title} {:.0} or more since {t0:.3} s (peak {:.0})",
            a.level, a.peak
        ),
        (Quantity::Rula | Quantity::Reba, _) => format!(
            "subject {subject}: {severity} {title} ended after {:.2} s (peak {:.0})",
            a.duration_s, a.peak
        ),
        (_, 1) => format!(
            "subject {subject}: {severity} {title} above {:.0} {unit} since {t0:.3} s (peak {:.0} {unit})",
            a.level, a.peak
        ),
        _ => format!(
            "subject {subject}: {severity} {title} ended after {:.2} s (peak {:.0} {unit}, impulse {:.0} {unit} s)",
            a.duration_s, a.peak, a.impulse
        ),
    }
}

/// `t_ns − origin_ns`, s (negative before the origin).
fn seconds_from(t_ns: u64, origin_ns: u64) -> f64 {
    if t_ns >= origin_ns {
        (t_ns - origin_ns) as f64 * 1e-9
    } else {
        -((origin_ns - t_ns) as f64 * 1e-9)
    }
}

/// One-line summary of a loads frame: time, hand load, L5/S1 moments, compression.
pub fn describe_loads(f: &LoadFrame) -> String {
    describe_loads_from(f, 0)
}

/// [`describe_loads`] with the time in s from `origin_ns` (the session's start).
pub fn describe_loads_from(f: &LoadFrame, origin_ns: u64) -> String {
    format!(
        "t {:10.3} s  load {:4.1} kg  L5/S1 extension {:+7.1}  lateral {:+6.1}  twist {:+6.1} N m  compression {:5.0} N",
        seconds_from(f.estimate_time_ns, origin_ns),
        f.hand_load_kg,
        f.named[0],
        f.named[1],
        f.named[2],
        f.l5s1_compression_n
    )
}

/// A score field as text: `-` when not measured.
fn score(v: u8) -> String {
    if v == NOT_MEASURED {
        "-".into()
    } else {
        v.to_string()
    }
}

fn side(v: u8) -> &'static str {
    match v {
        0 => "right",
        1 => "left",
        _ => "-",
    }
}

/// One-line summary of a score frame: RULA and REBA with their action levels.
pub fn describe_scores(f: &ScoreFrame) -> String {
    format!(
        "t {:10.3} s  RULA {:>2} (action level {}, {} arm)  REBA {:>2} (action level {}, {} arm)  trunk {:+5.1} deg",
        f.estimate_time_ns as f64 * 1e-9,
        score(f.rula),
        score(f.rula_action_level),
        side(f.rula_side),
        score(f.reba),
        score(f.reba_action_level),
        side(f.reba_side),
        f.trunk_flexion_deg
    )
}

/// One-line summary of a scored lift: geometry at both ends, RWL and LI.
pub fn describe_lift(l: &LiftEvent) -> String {
    let end = |e: &ergostream_proto::NioshEnd| {
        format!(
            "H {:.0} V {:.0} cm A {:.0} deg RWL {:.1} kg LI {}",
            e.h_cm,
            e.v_cm,
            e.a_deg,
            e.rwl_kg,
            if e.li.is_finite() {
                format!("{:.2}", e.li)
            } else {
                "beyond range".into()
            }
        )
    };
    format!(
        "subject {}: lift of {:.1} kg {:.3}-{:.3} s  origin {}  destination {}  D {:.0} cm  F {:.2}/min  governs: {}",
        l.subject_id,
        l.load_kg,
        l.start_ns as f64 * 1e-9,
        l.end_ns as f64 * 1e-9,
        end(&l.origin),
        end(&l.destination),
        l.travel_cm,
        l.frequency_per_min,
        if l.governing == 1 { "destination" } else { "origin" }
    )
}
