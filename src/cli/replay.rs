//! `ergostream replay`.

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Result;
use clap::Args;

use super::interchange::RecordingArgs;
use super::IpcArgs;
use ergostream::ergo::replay::{Replay, ReplayConfig, MAX_PACED_GAP_S};

#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// Session file (`.ergo`), or any recording `import` reads (imported first).
    pub file: PathBuf,
    #[command(flatten)]
    pub recording: RecordingArgs,
    /// Recorded seconds per wall-clock second.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// As fast as possible.
    #[arg(long)]
    pub fast: bool,
    /// Start again from the beginning at the end (until Ctrl-C).
    #[arg(long = "loop")]
    pub repeat: bool,
    /// Publish as this subject (default: the recorded one).
    #[arg(long)]
    pub subject: Option<u32>,
    /// A load generator: publish the session as this many subjects (from --subject on),
    /// each starting at another point of it; IMU frames only.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub fan_out: u32,
    /// Stamp each IMU frame with the moment it is sent instead of its recorded time (to
    /// measure latencies downstream).
    #[arg(long)]
    pub stamp_at_send: bool,
    /// Publish on this gateway's streams (many subjects per sample, in 10 slices per
    /// frame period; see proto/README.md) instead of each subject's own topics.
    #[arg(long, value_name = "NAME")]
    pub gateway: Option<String>,
    #[command(flatten)]
    pub ipc: IpcArgs,
}

/// Width of the progress bar, characters.
const BAR: usize = 40;

pub fn run(args: &ReplayArgs) -> Result<()> {
    let session = args.recording.session(&args.file, args.subject.unwrap_or(1))?;
    let config = ReplayConfig {
        session: session.path().to_path_buf(),
        speed: args.speed,
        fast: args.fast,
        repeat: args.repeat,
        subject: args.subject,
        fan_out: args.fan_out,
        stamp_at_send: args.stamp_at_send,
        gateway: args.gateway.clone(),
    };
    let replay = Replay::open(config, &args.ipc.settings()?)?;
    if let Some((records, damage)) = replay.damage() {
        tracing::warn!("{damage}; replaying the {records} records before it");
    }
    let subjects = match args.fan_out {
        1 => format!("subject {}", replay.subject()),
        n => format!("as subjects {}-{}", replay.subject(), replay.subject() + (n - 1)),
    };
    eprintln!(
        "replaying {} ({} frames, {subjects}) {}",
        args.file.display(),
        replay.frames(),
        if args.fast {
            "as fast as possible".to_string()
        } else {
            format!("at {}x", args.speed)
        }
    );
    let terminal = std::io::stdout().is_terminal();
    let mut last_shown = Instant::now();
    let cpu_before = ergostream::support::clock::process_cpu_s();
    let report = replay.run(None, |done| {
        if terminal && last_shown.elapsed() > Duration::from_millis(250) {
            last_shown = Instant::now();
            let bar = (done * BAR as f64) as usize;
            print!(
                "\r[{}{}] {:5.1} %",
                "#".repeat(bar),
                " ".repeat(BAR - bar),
                done * 100.0
            );
            let _ = std::io::stdout().flush();
        }
    })?;
    if terminal {
        println!();
    }
    let cpu_s = ergostream::support::clock::process_cpu_s() - cpu_before;
    eprintln!(
        "replayed {} frames ({:.2} µs of CPU per subject-frame){}",
        report.frames,
        cpu_s * 1e6 / report.frames.max(1) as f64,
        match report.shortened_gaps {
            0 => String::new(),
            n => format!("; {n} pauses longer than {MAX_PACED_GAP_S} s replayed as one frame period"),
        }
    );
    Ok(())
}
