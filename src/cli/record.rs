//! `ergostream record`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use super::IpcArgs;
use ergostream::ergo::record::{RecordConfig, Recorder};
use ergostream::ingest::StreamEnd;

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
    /// Replace an existing session file (removed when the recording starts).
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub ipc: IpcArgs,
}

pub fn run(args: &RecordArgs) -> Result<()> {
    let config = RecordConfig {
        subject: args.subject,
        out: args.out.clone(),
        count: args.count,
        profile: args.profile.clone(),
        source: args.source.clone(),
        force: args.force,
    };
    let recorder = Recorder::open(config, &args.ipc.settings()?)?;
    let path = recorder.file().to_string();
    eprintln!(
        "subject {}: subscribed, waiting for frames; recording to {path}",
        args.subject
    );
    let r = recorder.run(None)?;
    eprintln!(
        "{path}: {} IMU frames, {} records, {} bytes{}",
        r.frames,
        r.records,
        r.bytes,
        if r.end == StreamEnd::Signal {
            "; stopped by signal"
        } else {
            ""
        }
    );
    Ok(())
}
