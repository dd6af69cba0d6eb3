//! `ergostream replay`: publish a session's IMU frames (and its truth and hand-load
//! records) on the live services with the recorded timing, so `run` processes them as
//! it would a suit. Frames go out unchanged (sequence numbers and sensor timestamps
//! as recorded; `--subject` rewrites the subject id).

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;
use ergostream_proto::{HandLoad, ImuFrame, Topic, TruthFrame};

use super::format::{open, Record};
use crate::cli::IpcArgs;
use crate::ipc::StreamPublisher;

#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// Session file (`.ergo`).
    pub file: PathBuf,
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
    #[command(flatten)]
    pub ipc: IpcArgs,
}

/// Reads every record of a session; a damaged tail is reported and the valid records
/// before it are kept.
pub fn load(path: &std::path::Path) -> Result<(super::format::Header, Vec<Record>)> {
    let mut reader = open(path)?;
    let mut records = Vec::new();
    while let Some(r) = reader.next_record() {
        match r {
            Ok(r) => records.push(r),
            Err(e) => {
                tracing::warn!("{e}; replaying the {} records before it", records.len());
                break;
            }
        }
    }
    Ok((reader.header, records))
}

pub fn run(args: &ReplayArgs) -> Result<()> {
    if !(args.speed.is_finite() && args.speed > 0.0) {
        bail!("--speed {}: must be a positive number", args.speed);
    }
    let (header, records) = load(&args.file)?;
    let subject = args.subject.unwrap_or(header.subject_id);
    let settings = args.ipc.settings()?;
    let node = settings.node(&format!("ergostream-replay-{}", std::process::id()))?;
    let imu = StreamPublisher::<ImuFrame>::new(&node, Topic::Imu, subject)?;
    let truth = StreamPublisher::<TruthFrame>::new(&node, Topic::Truth, subject)?;
    let hand_load = StreamPublisher::<HandLoad>::new(&node, Topic::HandLoad, subject)?;
    let frames = records.iter().filter(|r| matches!(r, Record::Imu(_))).count();
    let Some(t0) = records.iter().find_map(|r| match r {
        Record::Imu(f) => Some(f.timestamp_ns),
        _ => None,
    }) else {
        bail!("{}: no IMU frames to replay", args.file.display());
    };
    eprintln!(
        "replaying {} ({frames} frames, subject {subject}) {}",
        args.file.display(),
        if args.fast {
            "as fast as possible".to_string()
        } else {
            format!("at {}x", args.speed)
        }
    );
    let progress = std::io::stdout().is_terminal();
    let mut sent = 0u64;
    'outer: loop {
        let wall0 = Instant::now();
        let mut last_shown = Instant::now();
        for (i, r) in records.iter().enumerate() {
            match r {
                Record::Imu(f) => {
                    let mut f = **f;
                    f.subject_id = subject;
                    if !args.fast {
                        let due = wall0
                            + Duration::from_secs_f64(
                                f.timestamp_ns.saturating_sub(t0) as f64 * 1e-9 / args.speed,
                            );
                        let now = Instant::now();
                        if due > now && node.wait(due - now).is_err() {
                            break 'outer;
                        }
                    }
                    imu.send(&f).context("publishing an IMU frame")?;
                    sent += 1;
                    if progress && last_shown.elapsed() > Duration::from_millis(250) {
                        last_shown = Instant::now();
                        let done = (i + 1) as f64 / records.len() as f64;
                        let bar = (done * 40.0) as usize;
                        print!(
                            "\r[{}{}] {:5.1} %",
                            "#".repeat(bar),
                            " ".repeat(40 - bar),
                            done * 100.0
                        );
                        let _ = std::io::stdout().flush();
                    }
                }
                Record::Truth(t) => {
                    let mut t = **t;
                    t.subject_id = subject;
                    truth.send(&t).context("publishing a truth frame")?;
                }
                Record::HandLoad(h) => {
                    let mut h = *h;
                    h.subject_id = subject;
                    hand_load.send(&h).context("publishing a hand load")?;
                }
                Record::Annotation(_) | Record::Alert(_) => {}
            }
        }
        if !args.repeat {
            break;
        }
        if node.wait(Duration::ZERO).is_err() {
            break;
        }
    }
    if progress {
        println!();
    }
    eprintln!("replayed {sent} frames");
    Ok(())
}
