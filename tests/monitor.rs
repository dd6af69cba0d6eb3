//! The threshold monitor on synthetic signals: levels, minimum duration, hysteresis,
//! episode figures, interruption.

use ergostream::pipeline::monitor::{Events, Levels, Limits, Monitor, Phase, Quantity, Severity};

const MS: u64 = 1_000_000;

fn limits() -> Limits {
    Limits {
        compression_n: Levels {
            warning: Some(3400.0),
            critical: Some(6400.0),
        },
        extension_nm: Levels {
            warning: None,
            critical: None,
        },
        ..Limits::default()
    }
}

/// Feeds compression values at 100 Hz; returns the events with their frame index.
fn run(m: &mut Monitor, values: &[f64]) -> Vec<(usize, ergostream::pipeline::monitor::Alert)> {
    let mut out = Vec::new();
    for (k, v) in values.iter().enumerate() {
        for a in m.process(k as u64 * 10 * MS, k as u64, [0.0, 0.0, 0.0, *v]) {
            out.push((k, *a));
        }
    }
    out
}

#[test]
fn a_pulse_gives_one_alert_with_its_start_peak_end_and_impulse() {
    let mut m = Monitor::new(limits());
    // 10 frames at 4000 N (100 ms), one of them 4500, then back to 1000 N.
    let mut v = vec![1000.0; 5];
    v.extend([4000.0; 10]);
    v[9] = 4500.0;
    v.extend([1000.0; 10]);
    let ev = run(&mut m, &v);
    assert_eq!(ev.len(), 2, "{ev:?}");
    let (k0, start) = ev[0];
    assert_eq!(start.phase, Phase::Start);
    assert_eq!(
        (start.quantity, start.severity),
        (Quantity::Compression, Severity::Warning)
    );
    // Starts at the first sample at the level; raised after the 30 ms minimum.
    assert_eq!(start.start_ns, 50 * MS);
    assert_eq!(k0, 8);
    let (k1, end) = ev[1];
    assert_eq!(end.phase, Phase::End);
    assert_eq!(end.end_ns, 150 * MS);
    assert_eq!(k1, 18);
    assert_eq!(end.peak, 4500.0);
    // Sum of v dt over the samples at or above the release level after the first.
    let expected = (9.0 * 4000.0 + 500.0) * 0.01;
    assert!(
        (end.impulse - expected).abs() < 1e-9,
        "{} vs {expected}",
        end.impulse
    );
    assert_eq!(m.active().count(), 0);
}

#[test]
fn short_spikes_and_chatter_do_not_alert_twice() {
    let mut m = Monitor::new(limits());
    // 20 ms spike: below the minimum duration.
    let ev = run(&mut m, &[1000.0, 5000.0, 5000.0, 1000.0, 1000.0]);
    assert!(ev.is_empty(), "{ev:?}");
    // Noise around the level after an alert has started: it stays one alert until the
    // value stays below 95 % of the level.
    let mut m = Monitor::new(limits());
    let mut v = vec![3500.0; 6];
    for k in 0..30 {
        v.push(if k % 2 == 0 { 3350.0 } else { 3420.0 });
    }
    v.extend([2000.0; 6]);
    let ev = run(&mut m, &v);
    let starts = ev.iter().filter(|e| e.1.phase == Phase::Start).count();
    let ends = ev.iter().filter(|e| e.1.phase == Phase::End).count();
    assert_eq!((starts, ends), (1, 1), "{ev:?}");
}

#[test]
fn critical_and_warning_are_separate_alerts() {
    let mut m = Monitor::new(limits());
    let mut v = vec![7000.0; 10];
    v.extend([4000.0; 10]);
    v.extend([0.0; 10]);
    let ev = run(&mut m, &v);
    let kinds: Vec<(Phase, Severity)> = ev.iter().map(|e| (e.1.phase, e.1.severity)).collect();
    assert_eq!(
        kinds,
        vec![
            (Phase::Start, Severity::Warning),
            (Phase::Start, Severity::Critical),
            (Phase::End, Severity::Critical),
            (Phase::End, Severity::Warning),
        ]
    );
}

#[test]
fn an_interrupted_stream_ends_its_alerts() {
    let mut m = Monitor::new(limits());
    run(&mut m, &[4000.0; 10]);
    assert_eq!(m.active().count(), 1);
    let ends: Vec<_> = m.interrupt(9).copied().collect();
    assert_eq!(ends.len(), 1);
    assert_eq!(ends[0].phase, Phase::End);
    assert_eq!(ends[0].end_ns, 90 * MS);
    assert_eq!(m.active().count(), 0);
    assert_eq!(m.cumulative.frames, 10);
}

#[test]
fn a_frames_events_are_kept_in_order_up_to_the_list_size_and_cleared_at_once() {
    let mut m = Monitor::new(limits());
    let raised: Vec<_> = run(&mut m, &[7000.0; 10]).into_iter().map(|(_, a)| a).collect();
    assert_eq!(raised.len(), 2, "warning and critical start together");
    let mut events = Events::<3>::default();
    for a in raised.iter().chain(&raised) {
        events.push(*a);
    }
    let kept: Vec<_> = events.iter().map(|a| a.severity).collect();
    assert_eq!(kept, [raised[0].severity, raised[1].severity, raised[0].severity]);
    assert!(!events.push(raised[1]), "a full list refuses");
    events.clear();
    assert_eq!(events.iter().count(), 0);
    assert!(events.push(raised[1]));
    assert_eq!(
        events.iter().map(|a| a.severity).collect::<Vec<_>>(),
        [raised[1].severity]
    );
}

#[test]
fn lateral_and_twist_count_either_side_and_lifts_are_counted() {
    let mut m = Monitor::new(Limits {
        twist_nm: Levels {
            warning: Some(40.0),
            critical: None,
        },
        ..limits()
    });
    let mut n = 0;
    for k in 0..40u64 {
        let twist = if k < 20 { -50.0 } else { 0.0 };
        let ext = if (5..15).contains(&k) || (25..35).contains(&k) {
            100.0
        } else {
            0.0
        };
        n += m.process(k * 10 * MS, k, [ext, 0.0, twist, 500.0]).count();
    }
    assert_eq!(n, 2, "twist start and end");
    assert_eq!(m.cumulative.lifts, 2);
    assert!((m.cumulative.extension_impulse_nms - 20.0 * 100.0 * 0.01).abs() < 1e-9);
}

#[test]
fn bad_limits_name_the_field() {
    let mut l = limits();
    l.compression_n.critical = Some(3000.0);
    assert_eq!(
        l.validate().unwrap_err().to_string(),
        "compression.critical: must not be below the warning level"
    );
    let l = Limits {
        hysteresis: 1.5,
        ..limits()
    };
    assert!(l.validate().unwrap_err().to_string().starts_with("hysteresis"));
}
