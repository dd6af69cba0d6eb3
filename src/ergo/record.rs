//! Recording: what arrives on one subject's streams (IMU frames, truth, hand load,
//! alerts) into a session file, until stopped or a count of frames.
//!
//! Each record goes to the file in one write of its whole encoding, unbuffered; if a
//! write fails (a full disk), the file is cut back to the end of the last whole record
//! and the recording fails naming the error.
//!
//! Unlike other outputs, the file is written in place, not to a temporary name: a
//! recording whose process dies stays readable under its own name up to its last
//! whole record. An existing file is refused before subscribing, or with `force`
//! replaced by a new file ([`crate::support::files::create_in_place`]).

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use ergostream_proto::{AlertEvent, HandLoad, ImuFrame, Topic, TruthFrame};
use iceoryx2::prelude::*;

use super::format::{Header, Record, SessionWriter};
use crate::ingest::{run_stream, StreamEnd, StreamEvent};
use crate::ipc::{IpcError, IpcSettings, StreamSubscriber};
use crate::support::files::{check_outputs, create_in_place, WriteError};

/// What to record.
#[derive(Debug, Clone)]
pub struct RecordConfig {
    pub subject: u32,
    /// Session file to write (`.ergo`).
    pub out: PathBuf,
    /// Stop after this many IMU frames.
    pub count: Option<u64>,
    /// Subject profile stored in the header.
    pub profile: String,
    /// Where the frames come from, stored in the header.
    pub source: String,
    /// Replace an existing `out`.
    pub force: bool,
}

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The file exists (without `force`) or could not be created.
    #[error(transparent)]
    Output(#[from] WriteError),
    #[error("writing {file}")]
    Header {
        file: String,
        #[source]
        source: std::io::Error,
    },
    /// The file was cut back to its last whole record.
    #[error("{file}: write failed after {records} whole records ({bytes} bytes kept)")]
    Write {
        file: String,
        records: u64,
        bytes: u64,
        #[source]
        source: std::io::Error,
    },
    #[error("syncing {file}")]
    Sync {
        file: String,
        #[source]
        source: std::io::Error,
    },
}

/// What a recording wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordReport {
    pub frames: u64,
    pub records: u64,
    pub bytes: u64,
    /// Why it ended: the count reached, or a stop request.
    pub end: StreamEnd,
}

/// A subject's streams subscribed and a session file open with its header, ready to
/// record.
pub struct Recorder {
    config: RecordConfig,
    file: String,
    node: Node<ipc::Service>,
    imu: StreamSubscriber<ImuFrame>,
    truth: StreamSubscriber<TruthFrame>,
    hand_load: StreamSubscriber<HandLoad>,
    alerts: StreamSubscriber<AlertEvent>,
    writer: SessionWriter<std::fs::File>,
}

impl Recorder {
    /// Subscribes to `config.subject`'s streams and creates the session file.
    pub fn open(config: RecordConfig, settings: &IpcSettings) -> Result<Recorder, RecordError> {
        check_outputs(&[], &[&config.out], config.force)?;
        let node = settings.node(&format!("ergostream-record-{}", std::process::id()))?;
        let imu = StreamSubscriber::new(&node, Topic::Imu, config.subject)?;
        let truth = StreamSubscriber::new(&node, Topic::Truth, config.subject)?;
        let hand_load = StreamSubscriber::new(&node, Topic::HandLoad, config.subject)?;
        let alerts = StreamSubscriber::new(&node, Topic::Alerts, config.subject)?;
        let file = config.out.display().to_string();
        let created = create_in_place(&config.out, config.force)?;
        let header = Header::new(config.subject, &config.profile, &config.source, 100.0);
        let writer = SessionWriter::new(created, &header).map_err(|source| RecordError::Header {
            file: file.clone(),
            source,
        })?;
        Ok(Recorder {
            config,
            file,
            node,
            imu,
            truth,
            hand_load,
            alerts,
            writer,
        })
    }

    /// The session file's name.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// Records until `config.count` frames, or a stop request: `stop` turning true, or
    /// without `stop`, SIGINT/SIGTERM.
    pub fn run(self, stop: Option<&AtomicBool>) -> Result<RecordReport, RecordError> {
        let Recorder {
            config,
            file,
            node,
            imu,
            truth,
            hand_load,
            alerts,
            mut writer,
        } = self;
        let count = config.count.unwrap_or(u64::MAX);
        let mut frames = 0u64;
        let mut failure: Option<std::io::Error> = None;
        let end = run_stream(&node, &imu, stop, |event| -> Result<_, IpcError> {
            let (StreamEvent::Frame(f) | StreamEvent::History(f)) = event else {
                return Ok(CallbackProgression::Continue);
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
                    return Ok(CallbackProgression::Stop);
                }
            }
            while let Ok(Some(h)) = hand_load.receive() {
                if !write(Record::HandLoad(h)) {
                    return Ok(CallbackProgression::Stop);
                }
            }
            while let Ok(Some(a)) = alerts.receive() {
                if !write(Record::Alert(a)) {
                    return Ok(CallbackProgression::Stop);
                }
            }
            if !write(Record::Imu(Box::new(*f))) {
                return Ok(CallbackProgression::Stop);
            }
            frames += 1;
            if frames >= count {
                Ok(CallbackProgression::Stop)
            } else {
                Ok(CallbackProgression::Continue)
            }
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
        let out = writer.into_inner();
        if let Some(source) = failure {
            // Drop a torn last record: the file ends with the last whole one.
            let _ = out.set_len(bytes);
            return Err(RecordError::Write {
                file,
                records,
                bytes,
                source,
            });
        }
        out.sync_all()
            .map_err(|source| RecordError::Sync { file, source })?;
        Ok(RecordReport {
            frames,
            records,
            bytes,
            end,
        })
    }
}

crate::ipc::ipc_error_from!(RecordError);
