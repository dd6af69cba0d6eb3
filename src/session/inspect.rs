//! `ergostream inspect`: what a session file holds.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use ergostream_proto::N_SENSORS;

use super::format::{open, Record};

#[derive(Debug, Clone, Args)]
pub struct InspectArgs {
    /// Session file (`.ergo`).
    pub file: PathBuf,
}

/// A session's contents, counted.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Summary {
    pub imu_frames: u64,
    pub truth_frames: u64,
    pub first_ns: Option<u64>,
    pub last_ns: u64,
    /// Sequence gaps: (after sequence, frames missing).
    pub gaps: Vec<(u64, u64)>,
    /// Missing samples per sensor.
    pub dropouts: [u64; N_SENSORS],
    /// (sensor time ns, kg)
    pub load_changes: Vec<(u64, f64)>,
    pub alerts: Vec<ergostream_proto::AlertEvent>,
    pub annotations: Vec<(u64, String)>,
    /// The reader's complaint about a damaged tail.
    pub damage: Option<String>,
}

pub fn summarize(path: &std::path::Path) -> Result<(super::format::Header, Summary)> {
    let mut reader = open(path)?;
    let mut s = Summary::default();
    let mut last_seq: Option<u64> = None;
    while let Some(r) = reader.next_record() {
        match r {
            Err(e) => {
                s.damage = Some(e.to_string());
                break;
            }
            Ok(Record::Imu(f)) => {
                s.imu_frames += 1;
                s.first_ns.get_or_insert(f.timestamp_ns);
                s.last_ns = f.timestamp_ns;
                if let Some(l) = last_seq {
                    if f.sequence > l.saturating_add(1) {
                        s.gaps.push((l, f.sequence - l - 1));
                    }
                }
                last_seq = Some(f.sequence);
                for (i, d) in s.dropouts.iter_mut().enumerate() {
                    if f.valid_mask & (1 << i) == 0 {
                        *d += 1;
                    }
                }
            }
            Ok(Record::Truth(_)) => s.truth_frames += 1,
            Ok(Record::HandLoad(h)) => s.load_changes.push((h.timestamp_ns, h.kg)),
            Ok(Record::Alert(a)) => s.alerts.push(a),
            Ok(Record::Annotation(a)) => s.annotations.push((a.timestamp_ns, a.text)),
        }
    }
    Ok((reader.header, s))
}

pub fn run(args: &InspectArgs) -> Result<()> {
    let (h, s) = summarize(&args.file)?;
    let t0 = s.first_ns.unwrap_or(0);
    let rel = |t: u64| t.saturating_sub(t0) as f64 * 1e-9;
    println!("{}", args.file.display());
    println!(
        "  session version {}, proto version {}, subject {} ({}), {} Hz, source {}",
        h.session_version, h.proto_version, h.subject_id, h.subject_profile, h.rate_hz, h.source
    );
    println!(
        "  {} IMU frames over {:.2} s, {} truth frames, {} alert events",
        s.imu_frames,
        rel(s.last_ns),
        s.truth_frames,
        s.alerts.len()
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
    println!("  load changes: {}", s.load_changes.len());
    for (t, kg) in s.load_changes.iter().take(20) {
        println!("    {:8.2} s  {kg:.1} kg", rel(*t));
    }
    for a in s.alerts.iter().take(20) {
        println!(
            "    alert {:8.2} s  {}",
            rel(if a.phase == 1 { a.start_ns } else { a.end_ns }),
            crate::describe::describe_alert(a)
        );
    }
    if s.alerts.len() > 20 {
        println!("    ... {} more alert events", s.alerts.len() - 20);
    }
    for (t, text) in &s.annotations {
        println!("  annotation {:8.2} s  {text}", rel(*t));
    }
    if let Some(d) = &s.damage {
        println!("  damaged: {d}");
    }
    Ok(())
}
