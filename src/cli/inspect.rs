//! `ergostream inspect`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use ergostream::session::inspect::summarize;
use ergostream::session::reader;

#[derive(Debug, Clone, Args)]
pub struct InspectArgs {
    /// Session file (`.ergo`).
    pub file: PathBuf,
}

pub fn run(args: &InspectArgs) -> Result<()> {
    let session = reader::read(&args.file)?;
    let (h, s) = (&session.header, summarize(&session));
    let t0 = s.first_ns.unwrap_or(0);
    let rel = |t: u64| t.saturating_sub(t0) as f64 * 1e-9;
    println!("{}", args.file.display());
    println!(
        "  session version {}, proto version {}, subject {} ({}), {} Hz, source {}",
        h.session_version, h.proto_version, h.subject_id, h.subject_profile, h.rate_hz, h.source
    );
    println!(
        "  {} IMU frames over {:.2} s, {} truth frames, {} alert events",
        session.frames.len(),
        rel(s.last_ns),
        session.truth.len(),
        session.alerts.len()
    );
    let lost: u64 = s.gaps.iter().map(|g| g.1).sum();
    println!("  gaps: {} ({lost} frames)", s.gaps.len());
    for (after, n) in s.gaps.iter().take(10) {
        println!("    after sequence {after}: {n} missing");
    }
    let dropped: Vec<String> = s
        .dropouts
        .iter()
        .enumerate()
        .filter(|(_, &n)| n > 0)
        .map(|(i, n)| format!("{} {n}", h.sensor_layout.get(i).map_or("?", |s| s.as_str())))
        .collect();
    println!(
        "  sensor dropouts: {}",
        if dropped.is_empty() {
            "none".into()
        } else {
            dropped.join(", ")
        }
    );
    println!("  load changes: {}", session.hand_loads.len());
    for l in session.hand_loads.iter().take(20) {
        println!("    {:8.2} s  {:.1} kg", rel(l.timestamp_ns), l.kg);
    }
    for a in session.alerts.iter().take(20) {
        println!(
            "    alert {:8.2} s  {}",
            rel(if a.phase == 1 { a.start_ns } else { a.end_ns }),
            ergostream::describe::describe_alert(a)
        );
    }
    if session.alerts.len() > 20 {
        println!("    ... {} more alert events", session.alerts.len() - 20);
    }
    for a in &session.annotations {
        println!("  annotation {:8.2} s  {}", rel(a.timestamp_ns), a.text);
    }
    if let Some(d) = &session.damage {
        println!("  damaged: {d}");
    }
    Ok(())
}
