//! `ergostream record`: write what arrives on one subject's streams (IMU frames, truth,
//! hand load, alerts) into a session file, until Ctrl-C/SIGTERM or `--count`.
//!
//! Each record goes to the file in one write of its whole encoding, unbuffered; if a
//! write fails (a full disk), the file is cut back to the end of the last whole record
//! and the command fails naming the error.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use ergostream_proto::{AlertEvent, HandLoad, ImuFrame, Topic, TruthFrame};
use iceoryx2::prelude::CallbackProgression;

use super::format::{Header, Record, SessionWriter};
use crate::cli::IpcArgs;
use crate::ingest::{run_stream, StreamEnd, StreamEvent};
use crate::ipc::StreamSubscriber;

#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    #[arg(long, default_value_t = 1)]
    pub subject: u32,
    /// Session file to write (`.ergo`).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Stop after this many IMU frames.
    #[arg(long)]
    pub count: Option<u64>,
    /// Subject profile stored in the header.
    #[arg(long, default_value = "paper")]
    pub profile: String,
    /// Where the frames come from, stored in the header.
    #[arg(long, default_value = "live")]
    pub source: String,
    #[command(flatten)]
    pub ipc: IpcArgs,
}

pub fn run(args: &RecordArgs) -> Result<()> {
    let settings = args.ipc.settings()?;
    let node = settings.node(&format!("ergostream-record-{}", std::process::id()))?;
    let imu = StreamSubscriber::<ImuFrame>::new(&node, Topic::Imu, args.subject)?;
    let truth = StreamSubscriber::<TruthFrame>::new(&node, Topic::Truth, args.subject)?;
    let hand_load = StreamSubscriber::<HandLoad>::new(&node, Topic::HandLoad, args.subject)?;
    let alerts = StreamSubscriber::<AlertEvent>::new(&node, Topic::Alerts, args.subject)?;
    let path = args.out.display().to_string();
    let file = std::fs::File::create(&args.out).with_context(|| format!("creating {path}"))?;
    let header = Header::new(args.subject, &args.profile, &args.source, 100.0);
    let mut writer = SessionWriter::new(file, &header).with_context(|| format!("writing {path}"))?;
    eprintln!(
        "subject {}: subscribed, waiting for frames; recording to {path}",
        args.subject
    );
    let count = args.count.unwrap_or(u64::MAX);
    let mut frames = 0u64;
    let mut failure: Option<std::io::Error> = None;
    let end = run_stream(&node, &imu, None, |event| {
        Ok::<_, crate::ipc::IpcError>((|| {
            let (StreamEvent::Frame(f) | StreamEvent::History(f)) = event else {
                return CallbackProgression::Continue;
            };
            let mut write = |r: Record| match writer.write(&r) {
                Ok(()) => true,
                Err(e) => {
                    failure = Some(e);
                    false
                }
            };
            while let Ok(Some(t)) = truth.receive() {
                if !write(Record::Truth(Box::new(t))) {
                    return CallbackProgression::Stop;
                }
            }
            while let Ok(Some(h)) = hand_load.receive() {
                if !write(Record::HandLoad(h)) {
                    return CallbackProgression::Stop;
                }
            }
            while let Ok(Some(a)) = alerts.receive() {
                if !write(Record::Alert(a)) {
                    return CallbackProgression::Stop;
                }
            }
            if !write(Record::Imu(Box::new(*f))) {
                return CallbackProgression::Stop;
            }
            frames += 1;
            if frames >= count {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        })())
    })?;
    // The truth of the last frame arrives just after it.
    let _ = node.wait(std::time::Duration::from_millis(50));
    while let Ok(Some(t)) = truth.receive() {
        if failure.is_none() {
            if let Err(e) = writer.write(&Record::Truth(Box::new(t))) {
                failure = Some(e);
            }
        }
    }
    let (bytes, records) = (writer.bytes, writer.records);
    let file = writer.into_inner();
    if let Some(e) = failure {
        // Drop a torn last record: the file ends with the last whole one.
        let _ = file.set_len(bytes);
        return Err(e).with_context(|| {
            format!("{path}: write failed after {records} whole records ({bytes} bytes kept)")
        });
    }
    file.sync_all().with_context(|| format!("syncing {path}"))?;
    eprintln!(
        "{path}: {frames} IMU frames, {records} records, {bytes} bytes{}",
        if end == StreamEnd::Signal {
            "; stopped by signal"
        } else {
            ""
        }
    );
    Ok(())
}
