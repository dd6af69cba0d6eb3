//! Replay: a session's IMU frames (and its truth and hand-load records) published on
//! the live services with the recorded timing, so `run` processes them as it would a
//! suit. Frames go out unchanged (sequence numbers and sensor timestamps as recorded;
//! a subject given rewrites the subject id). Repeating, each pass after the first
//! shifts sequence numbers and sensor times (frames, truth, hand loads) past the end
//! of the previous one, so the stream continues instead of restarting.
//!
//! Fanned out (a load generator), one session is published as several subjects at
//! once, each starting at another point of it: subject `first + j` of `n` sends, with
//! frame `k`'s sequence number and time, the content of frame `(k + j·len/n) mod len`.
//! Only IMU frames go out then (no truth, no hand loads), and the content jumps once
//! per pass where it wraps around.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ergostream_proto::{is_gateway_name, HandLoad, ImuFrame, Topic, TruthFrame, MAX_GATEWAY_NAME};
use iceoryx2::prelude::*;

use super::format::SessionError;
use super::reader::{self, RecordRef, Session};
use crate::ipc::{sleep_until, GatewayPublisher, IpcError, IpcFrameError, IpcSettings, StreamPublisher};
use crate::support::clock::PACING_SPEED_RANGE;

/// Longest pause between two IMU frames a paced replay keeps, s: a longer one (a
/// recording paused, a clock jump) is replayed as one frame period and reported, so a
/// replay never sleeps for hours without a word. 10 s is well past the 250 ms after
/// which the service reports its source lost, so the service sees the same loss.
pub const MAX_PACED_GAP_S: f64 = 10.0;

/// Longest a paced replay sleeps before it looks at its stop request again.
const STOP_CHECK: Duration = Duration::from_millis(50);

/// What to replay, and how.
#[derive(Debug, Clone)]
pub struct ReplayConfig {
    /// Session file (`.ergo`).
    pub session: PathBuf,
    /// Recorded seconds per wall-clock second.
    pub speed: f64,
    /// As fast as possible.
    pub fast: bool,
    /// Start again from the beginning at the end, until stopped.
    pub repeat: bool,
    /// Publish as this subject (default: the recorded one).
    pub subject: Option<u32>,
    /// Subjects to publish the session as, from `subject` on (1: as recorded).
    pub fan_out: u32,
    /// Stamp each IMU frame with CLOCK_MONOTONIC at sending instead of its recorded
    /// time (for end-to-end latencies).
    pub stamp_at_send: bool,
    /// Publish on this gateway's IMU stream (many subjects per sample) instead of each
    /// subject's own topic.
    pub gateway: Option<String>,
}

/// Groups a gateway replay spreads each frame period's subjects over (one slice each,
/// evenly spaced), as independent suits would arrive: at most this many...
pub const GATEWAY_SLOTS: usize = 10;
/// ...and at least this many subjects per slice when there are as many: a receiver's
/// wake-up, and the caches it finds cold, then serve many frames.
pub const GATEWAY_MIN_SLICE: usize = 100;

/// Where the hand loads go (the IMU frames' way).
enum HandLoadSink {
    Topic(StreamPublisher<HandLoad>),
    Gateway(GatewayPublisher<HandLoad>),
}

/// Where the IMU frames go.
enum ImuSink {
    /// One topic per subject.
    Topics(Vec<StreamPublisher<ImuFrame>>),
    /// A gateway's stream, in [`GATEWAY_SLOTS`] slices per frame period.
    Gateway {
        publisher: Box<GatewayPublisher<ImuFrame>>,
        staged: Vec<ImuFrame>,
    },
}

/// Subjects one replay may fan a session out to (the thousand per host the service is
/// sized for, as `simulate --subjects`).
pub const FAN_OUT_RANGE: std::ops::RangeInclusive<u32> = 1..=1000;

/// Why a replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("--speed {}: must be between 0.01 and 1000", crate::support::text::Shown(*.0))]
    Speed(f64),
    #[error(transparent)]
    Session(#[from] SessionError),
    #[error("--fan-out {fan_out}: must be between 1 and 1000, and the last subject id within 2^32 (first {first})")]
    FanOut { fan_out: u32, first: u32 },
    #[error("--gateway `{0}`: not a gateway name (1 to {MAX_GATEWAY_NAME} letters, digits, `-` or `_`)")]
    Gateway(String),
    #[error("{file}: no IMU frames to replay")]
    NoFrames { file: String },
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("recorded times beyond what can be paced")]
    Pacing,
    #[error("publishing {what}")]
    Publish {
        what: &'static str,
        #[source]
        source: IpcFrameError,
    },
}

/// What a replay sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReplayReport {
    /// IMU frames published, over all passes and subjects.
    pub frames: u64,
    /// Pauses longer than [`MAX_PACED_GAP_S`] replayed as one frame period, per pass.
    pub shortened_gaps: u64,
}

/// A session read and its subject's services open, ready to publish.
pub struct Replay {
    config: ReplayConfig,
    session: Session,
    subject: u32,
    node: Node<ipc::Service>,
    imu: ImuSink,
    /// Subjects published as.
    fan_out: usize,
    /// Without fan-out only.
    truth: Option<StreamPublisher<TruthFrame>>,
    hand_load: Option<HandLoadSink>,
}

impl Replay {
    /// Reads the session (a damaged tail is left off: [`Replay::damage`]) and opens
    /// the services of the subject to publish as.
    pub fn open(config: ReplayConfig, settings: &IpcSettings) -> Result<Replay, ReplayError> {
        if !(config.speed.is_finite() && PACING_SPEED_RANGE.contains(&config.speed)) {
            return Err(ReplayError::Speed(config.speed));
        }
        let session = reader::read(&config.session)?;
        if session.frames.is_empty() {
            return Err(ReplayError::NoFrames { file: session.file });
        }
        let subject = config.subject.unwrap_or(session.header.subject_id);
        let fan_out = config.fan_out;
        if !FAN_OUT_RANGE.contains(&fan_out) || subject.checked_add(fan_out - 1).is_none() {
            return Err(ReplayError::FanOut {
                fan_out,
                first: subject,
            });
        }
        if let Some(g) = config.gateway.as_deref().filter(|g| !is_gateway_name(g)) {
            return Err(ReplayError::Gateway(g.into()));
        }
        let topics = match (&config.gateway, fan_out) {
            (Some(_), 1) => 1,
            (Some(_), _) => 0,
            (None, 1) => 3,
            (None, _) => 1,
        };
        crate::ipc::reserve_open_files(fan_out as usize, topics)?;
        let node = settings.node(&format!("ergostream-replay-{}", std::process::id()))?;
        let imu = match &config.gateway {
            Some(g) => ImuSink::Gateway {
                publisher: Box::new(GatewayPublisher::new(&node, Topic::Imu, g)?),
                staged: Vec::with_capacity(fan_out as usize),
            },
            None => ImuSink::Topics(
                (0..fan_out)
                    .map(|j| StreamPublisher::new(&node, Topic::Imu, subject + j))
                    .collect::<Result<Vec<_>, _>>()?,
            ),
        };
        let single = fan_out == 1;
        let truth = single
            .then(|| StreamPublisher::new(&node, Topic::Truth, subject))
            .transpose()?;
        let hand_load = match (&config.gateway, single) {
            (_, false) => None,
            (Some(g), true) => Some(HandLoadSink::Gateway(GatewayPublisher::new(
                &node,
                Topic::HandLoad,
                g,
            )?)),
            (None, true) => Some(HandLoadSink::Topic(StreamPublisher::new(
                &node,
                Topic::HandLoad,
                subject,
            )?)),
        };
        Ok(Replay {
            config,
            session,
            subject,
            node,
            imu,
            fan_out: fan_out as usize,
            truth,
            hand_load,
        })
    }

    /// IMU frames in one pass.
    pub fn frames(&self) -> usize {
        self.session.frames.len()
    }

    /// The subject published as.
    pub fn subject(&self) -> u32 {
        self.subject
    }

    /// Records read before the session's damage, and the damage.
    pub fn damage(&self) -> Option<(usize, &SessionError)> {
        self.session.damage.as_ref().map(|d| (self.session.records(), d))
    }

    /// Publishes the session, once or repeating, until the end or a stop request:
    /// `stop` turning true, or SIGINT/SIGTERM (iceoryx2's handling). `progress` hears
    /// the share of the pass done (0-1) after each IMU frame.
    pub fn run(
        self,
        stop: Option<&AtomicBool>,
        mut progress: impl FnMut(f64),
    ) -> Result<ReplayReport, ReplayError> {
        let Replay {
            config,
            session,
            subject,
            node,
            mut imu,
            fan_out,
            truth,
            hand_load,
        } = self;
        let stopped = || stop.is_some_and(|s| s.load(Ordering::Relaxed));
        let publish = |what| move |source| ReplayError::Publish { what, source };
        let frames = &session.frames;
        let t0 = frames[0].timestamp_ns;
        // Shift of each further pass: one period past the last frame.
        let (last_seq, last_ns) = frames.iter().fold((0, t0), |acc, f| {
            (acc.0.max(f.sequence), acc.1.max(f.timestamp_ns))
        });
        let period_ns = (1e9 / session.header.rate_hz) as u64;
        let max_gap_ns = (MAX_PACED_GAP_S * 1e9) as u64;
        let (seq_step, time_step) = (
            last_seq.saturating_add(1),
            (last_ns - t0).saturating_add(period_ns),
        );
        let mut shortened_gaps = 0u64;
        let records = session.records() as f64;
        let mut sent = 0u64;
        let mut pass: u64 = 0;
        let len = frames.len();
        let offsets: Vec<usize> = (0..fan_out).map(|j| j * len / fan_out).collect();
        let slots = match imu {
            ImuSink::Gateway { .. } => (fan_out / GATEWAY_MIN_SLICE).clamp(1, GATEWAY_SLOTS),
            ImuSink::Topics(_) => 1,
        };
        let per_slot = fan_out.div_ceil(slots);
        let slot_ns = period_ns as f64 / config.speed / slots as f64;
        'outer: loop {
            let (seq_shift, time_shift) = (pass.saturating_mul(seq_step), pass.saturating_mul(time_step));
            let wall0 = Instant::now();
            // Recorded time left out of the pacing (long pauses), and the previous frame's.
            let (mut left_out_ns, mut previous_ns) = (0u64, t0);
            let mut k = 0usize;
            for (i, r) in session.in_file_order().enumerate() {
                match r {
                    RecordRef::Imu(f) => {
                        let mut f = *f;
                        f.subject_id = subject;
                        let gap_ns = f.timestamp_ns.saturating_sub(previous_ns);
                        if gap_ns > max_gap_ns {
                            left_out_ns += gap_ns - period_ns.min(gap_ns);
                            if pass == 0 {
                                shortened_gaps += 1;
                                tracing::warn!(
                                    record = i,
                                    sequence = f.sequence,
                                    gap_s = gap_ns as f64 * 1e-9,
                                    "a pause longer than {MAX_PACED_GAP_S} s is replayed as one frame period"
                                );
                            }
                        }
                        previous_ns = previous_ns.max(f.timestamp_ns);
                        let offset_s = f.timestamp_ns.saturating_sub(t0).saturating_sub(left_out_ns) as f64
                            * 1e-9
                            / config.speed;
                        f.sequence = f.sequence.saturating_add(seq_shift);
                        f.timestamp_ns = f.timestamp_ns.saturating_add(time_shift);
                        let due0 = Duration::try_from_secs_f64(offset_s)
                            .ok()
                            .and_then(|d| wall0.checked_add(d))
                            .ok_or(ReplayError::Pacing)?;
                        for slot in 0..slots {
                            if !config.fast {
                                let due = due0 + Duration::from_nanos((slot as f64 * slot_ns) as u64);
                                loop {
                                    let now = Instant::now();
                                    if due <= now {
                                        break;
                                    }
                                    if stopped() || sleep_until(&node, due.min(now + STOP_CHECK)) {
                                        break 'outer;
                                    }
                                }
                            }
                            if stopped() {
                                break 'outer;
                            }
                            let subjects = slot * per_slot..((slot + 1) * per_slot).min(fan_out);
                            for j in subjects {
                                let mut g = f;
                                if j > 0 {
                                    let from = &frames[(k + offsets[j]) % len];
                                    g.samples = from.samples;
                                    g.valid_mask = from.valid_mask;
                                    g.subject_id = subject + j as u32;
                                }
                                if config.stamp_at_send {
                                    g.timestamp_ns = crate::support::clock::monotonic_ns();
                                }
                                match &mut imu {
                                    ImuSink::Topics(p) => p[j].send(&g).map(drop),
                                    ImuSink::Gateway { staged, .. } => {
                                        staged.push(g);
                                        Ok(())
                                    }
                                }
                                .map_err(publish("an IMU frame"))?;
                            }
                            if let ImuSink::Gateway { publisher, staged } = &mut imu {
                                publisher.send(staged).map_err(publish("IMU frames"))?;
                                staged.clear();
                            }
                        }
                        sent += fan_out as u64;
                        k += 1;
                        progress((i + 1) as f64 / records);
                    }
                    RecordRef::Truth(t) => {
                        let mut t = *t;
                        t.subject_id = subject;
                        t.sequence = t.sequence.saturating_add(seq_shift);
                        t.timestamp_ns = t.timestamp_ns.saturating_add(time_shift);
                        if let Some(truth) = &truth {
                            truth.send(&t).map_err(publish("a truth frame"))?;
                        }
                    }
                    RecordRef::HandLoad(h) => {
                        let mut h = *h;
                        h.subject_id = subject;
                        h.timestamp_ns = h.timestamp_ns.saturating_add(time_shift);
                        match &hand_load {
                            Some(HandLoadSink::Topic(p)) => p.send(&h).map(drop),
                            Some(HandLoadSink::Gateway(p)) => p.send(&[h]),
                            None => Ok(()),
                        }
                        .map_err(publish("a hand load"))?;
                    }
                    RecordRef::Annotation(_) | RecordRef::Alert(_) => {}
                }
            }
            if !config.repeat {
                break;
            }
            pass += 1;
            if stopped() || sleep_until(&node, Instant::now()) {
                break;
            }
        }
        Ok(ReplayReport {
            frames: sent,
            shortened_gaps,
        })
    }
}

crate::ipc::ipc_error_from!(ReplayError);
