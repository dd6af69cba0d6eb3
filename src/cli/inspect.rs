//! `ergostream inspect`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use super::BodyArgs;
use ergostream::ergo::format;
use ergostream::ergo::inspect::{summarize, LISTED};

#[derive(Debug, Clone, Args)]
pub struct InspectArgs {
    /// Session file (`.ergo`), or any recording `import` reads (imported on the way).
    pub file: PathBuf,
    #[command(flatten)]
    pub recording: super::interchange::RecordingArgs,
    /// The body model whose joints the layout's missing sensors leave assumed.
    #[command(flatten)]
    pub body: BodyArgs,
}

pub fn run(args: &InspectArgs) -> Result<()> {
    let model = args.body.build()?;
    let session = args.recording.session(&args.file, 1)?;
    let mut reader = format::open(session.path())?;
    let (s, damage) = summarize(&mut reader);
    let h = &reader.header;
    let layout = h.layout()?;
    let t0 = s.first_ns.unwrap_or(0);
    let rel = |t: u64| t.saturating_sub(t0) as f64 * 1e-9;
    println!("{}", args.file.display());
    println!(
        "  session version {}, proto version {}, subject {} ({}), {} Hz, source {}",
        h.session_version, h.proto_version, h.subject_id, h.subject_profile, h.rate_hz, h.source
    );
    println!("  sensor layout: {layout}");
    if let Some(n) = &s.stated_n_pose {
        println!("  stated N-pose: {} ({} sensors)", n.source, n.sensors.len());
    }
    if let Some(frames) = s.stated_n_pose.as_ref().map(|n| &n.calibration_frames) {
        if !frames.is_empty() {
            println!("  the recording's calibration frames: {}", frames.join(", "));
        }
    }
    match layout.require_pelvis() {
        Err(e) => println!("  the pipeline cannot run this layout: {e}"),
        Ok(_) => {
            let assumed = ergostream::pipeline::assumed_joints(&model, layout)?;
            if !assumed.is_empty() {
                println!("  assumed joints (no sensor): {}", assumed.join(", "));
            }
        }
    }
    println!(
        "  {} IMU frames over {:.2} s, {} truth frames, {} alert events",
        s.frames,
        rel(s.last_ns),
        s.truth,
        s.alerts
    );
    println!(
        "  gaps: {} ({} frames) between the frames the checks accept",
        s.gaps, s.lost
    );
    for (after, n) in &s.first_gaps {
        println!("    after sequence {after}: {n} missing");
    }
    println!("  {}", s.screen);
    for o in &s.screen.offenders {
        println!("    {o}");
    }
    let dropped: Vec<String> = layout
        .sites()
        .map(|site| (site, s.dropouts[site as usize]))
        .filter(|(_, n)| *n > 0)
        .map(|(site, n)| format!("{} {n}", site.name()))
        .collect();
    println!(
        "  sensor dropouts: {}",
        if dropped.is_empty() {
            "none".into()
        } else {
            dropped.join(", ")
        }
    );
    let silent = s.silent(layout);
    if !silent.is_empty() {
        let names: Vec<&str> = silent.iter().map(|s| s.name()).collect();
        println!(
            "  never reports: {} (in the layout, without a sample in any frame)",
            names.join(", ")
        );
    }
    println!("  load changes: {}", s.hand_loads);
    for l in &s.first_hand_loads {
        println!("    {:8.2} s  {:.1} kg", rel(l.timestamp_ns), l.kg);
    }
    for a in &s.first_alerts {
        println!(
            "    alert {:8.2} s  {}",
            rel(if a.phase == 1 { a.start_ns } else { a.end_ns }),
            ergostream::service::describe::describe_alert(a)
        );
    }
    if s.alerts > LISTED as u64 {
        println!("    ... {} more alert events", s.alerts - LISTED as u64);
    }
    for a in &s.first_annotations {
        println!("  annotation {:8.2} s  {}", rel(a.timestamp_ns), a.text);
    }
    if s.annotations > s.first_annotations.len() as u64 {
        println!(
            "  ... {} more annotations",
            s.annotations - s.first_annotations.len() as u64
        );
    }
    if let Some(d) = &damage {
        println!("  damaged: {d}");
    }
    Ok(())
}
