//! `ergostream replay`: publish a session's IMU frames (and its truth and hand-load
//! records) on the live services with the recorded timing, so `run` processes them as
//! it would a suit. Frames go out unchanged (sequence numbers and sensor timestamps
//! as recorded; `--subject` rewrites the subject id). With `--loop`, each pass after
//! the first shifts sequence numbers and sensor times (frames, truth, hand loads)
//! past the end of the previous one, so the stream continues instead of restarting.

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
    if !(args.speed.is_finite() && (0.01..=1000.0).contains(&args.speed)) {
        bail!("--speed {}: must be between 0.01 and 1000", args.speed);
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
    // Shift of each further pass: one period past the last frame.
    let (last_seq, last_ns) = records.iter().fold((0, t0), |acc, r| match r {
        Record::Imu(f) => (acc.0.max(f.sequence), acc.1.max(f.timestamp_ns)),
        _ => acc,
    });
    let period_ns = (1e9 / header.rate_hz) as u64;
    let (seq_step, time_step) = (last_seq + 1, last_ns - t0 + period_ns);
    let mut pass: u64 = 0;
    'outer: loop {
        let (seq_shift, time_shift) = (pass * seq_step, pass * time_step);
        let wall0 = Instant::now();
        let mut last_shown = Instant::now();
        for (i, r) in records.iter().enumerate() {
            match r {
                Record::Imu(f) => {
                    let mut f = **f;
                    f.subject_id = subject;
                    let offset_s = f.timestamp_ns.saturating_sub(t0) as f64 * 1e-9 / args.speed;
                    f.sequence += seq_shift;
                    f.timestamp_ns += time_shift;
                    if !args.fast {
                        let due = Duration::try_from_secs_f64(offset_s)
                            .ok()
                            .and_then(|d| wall0.checked_add(d))
                            .context("recorded times beyond what can be paced")?;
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
                    t.sequence += seq_shift;
                    t.timestamp_ns += time_shift;
                    truth.send(&t).context("publishing a truth frame")?;
                }
                Record::HandLoad(h) => {
                    let mut h = *h;
                    h.subject_id = subject;
                    h.timestamp_ns += time_shift;
                    hand_load.send(&h).context("publishing a hand load")?;
                }
                Record::Annotation(_) | Record::Alert(_) => {}
            }
        }
        if !args.repeat {
            break;
        }
        pass += 1;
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
