//! One-line human descriptions of wire messages, for logs and consoles.

use ergostream_proto::{AlertEvent, LoadFrame};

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
    let quantity = Quantity::ALL
        .get(a.quantity as usize)
        .map_or("unknown", |q| q.name());
    let unit = if a.quantity == Quantity::Compression as u32 {
        "N"
    } else {
        "N m"
    };
    let severity = if a.severity == 2 { "CRITICAL" } else { "warning" };
    if a.phase == 1 {
        format!(
            "subject {}: {severity} L5/S1 {quantity} above {:.0} {unit} since {:.3} s (peak {:.0} {unit})",
            a.subject_id,
            a.level,
            seconds_from(a.start_ns, origin_ns),
            a.peak
        )
    } else {
        format!(
            "subject {}: {severity} L5/S1 {quantity} ended after {:.2} s (peak {:.0} {unit}, impulse {:.0} {unit} s)",
            a.subject_id, a.duration_s, a.peak, a.impulse
        )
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

/// An error and its chain of causes, each once: `outer: cause: root` (some messages
/// already include their source's text).
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut message = e.to_string();
    let mut source = e.source();
    while let Some(cause) = source {
        let text = cause.to_string();
        if !message.contains(&text) {
            message = format!("{message}: {text}");
        }
        source = cause.source();
    }
    message
}
