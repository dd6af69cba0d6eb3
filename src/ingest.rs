//! Ingest: receive a subject's IMU stream, check every frame, hand valid ones on.
//!
//! Checks: finite numbers, unit quaternions, the sensor mask, sequence gaps (counted,
//! frame kept), duplicates and reordering (dropped), timestamps that go backward or
//! jump (dropped / counted). A stream that falls silent is reported lost; a publisher
//! whose process died is reported dead; when frames come back (a new simulator or
//! sensor host, whose sequence starts again) tracking restarts.

use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};

use ergostream_proto::{ImuFrame, N_SENSORS};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use crate::ipc::{GatewaySubscriber, IpcFrameError, IpcSetupError, StreamSubscriber, SOURCE_LOST_AFTER};
use ergostream_proto::plausible::{self, Implausible};
use ergostream_proto::Message;

/// A forward time step larger than this counts as a time jump, ns.
pub const TIME_JUMP_NS: u64 = 1_000_000_000;
pub use ergostream_proto::plausible::UNIT_TOLERANCE;

/// Why a frame was not passed on.
#[derive(Debug, Clone, PartialEq)]
pub enum Rejection {
    NonFinite {
        sensor: usize,
        field: &'static str,
    },
    NotUnit {
        sensor: usize,
        norm: f32,
    },
    UnknownSensors {
        mask: u32,
    },
    /// A component beyond the plausibility bound `max` ([`ergostream_proto::plausible`]).
    OutOfRange {
        sensor: usize,
        field: &'static str,
        value: f32,
        max: f64,
    },
    Duplicate {
        sequence: u64,
    },
    OutOfOrder {
        last: u64,
        got: u64,
    },
    TimeBackward {
        last_ns: u64,
        got_ns: u64,
    },
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Rejection::NonFinite { sensor, field } => write!(f, "sensor {sensor}: `{field}` is not finite"),
            Rejection::NotUnit { sensor, norm } => {
                write!(f, "sensor {sensor}: quaternion norm {norm} is not 1")
            }
            Rejection::UnknownSensors { mask } => {
                write!(f, "valid mask {mask:#x} names sensors beyond {N_SENSORS}")
            }
            Rejection::OutOfRange {
                sensor,
                field,
                value,
                max,
            } => write!(f, "sensor {sensor}: `{field}` {value:e} is beyond ±{max}"),
            Rejection::Duplicate { sequence } => write!(f, "sequence {sequence} received twice"),
            Rejection::OutOfOrder { last, got } => write!(f, "sequence {got} after {last}"),
            Rejection::TimeBackward { last_ns, got_ns } => {
                write!(f, "timestamp {got_ns} ns before {last_ns} ns")
            }
        }
    }
}

/// Running counts of what ingest saw.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct IngestCounts {
    pub accepted: u64,
    pub rejected: u64,
    /// Frames missing between accepted ones (sequence gaps).
    pub lost: u64,
    pub time_jumps: u64,
    /// Sensor samples missing from accepted frames.
    pub missing_samples: u64,
    /// Times a stream restarted (new publisher, sequence from the start).
    pub restarts: u64,
}

/// Per-stream checks, cheap and allocation-free.
#[derive(Debug, Default, Clone)]
pub struct FrameCheck {
    last_sequence: Option<u64>,
    last_timestamp_ns: u64,
    pub counts: IngestCounts,
}

impl FrameCheck {
    /// Forget the stream's position (its source went away).
    pub fn source_reset(&mut self) {
        if self.last_sequence.is_some() {
            self.counts.restarts += 1;
        }
        self.last_sequence = None;
    }

    /// Accepts or rejects one frame, updating the counts.
    pub fn check(&mut self, frame: &ImuFrame) -> Result<(), Rejection> {
        let r = self.inspect(frame);
        match r {
            Ok(()) => {
                self.counts.accepted += 1;
                self.counts.missing_samples += (N_SENSORS as u32 - frame.valid_mask.count_ones()) as u64;
                self.last_sequence = Some(frame.sequence);
                self.last_timestamp_ns = frame.timestamp_ns;
            }
            Err(_) => self.counts.rejected += 1,
        }
        r
    }

    fn inspect(&mut self, frame: &ImuFrame) -> Result<(), Rejection> {
        plausible::check_frame(frame).map_err(|e| match e {
            Implausible::UnknownSensors { mask } => Rejection::UnknownSensors { mask },
            Implausible::NonFinite { sensor, field } => Rejection::NonFinite { sensor, field },
            Implausible::NotUnit { sensor, norm } => Rejection::NotUnit { sensor, norm },
            Implausible::OutOfRange {
                sensor,
                field,
                value,
                max,
            } => Rejection::OutOfRange {
                sensor,
                field,
                value,
                max,
            },
        })?;
        if let Some(last) = self.last_sequence {
            if frame.sequence == last {
                return Err(Rejection::Duplicate { sequence: last });
            }
            if frame.sequence < last {
                return Err(Rejection::OutOfOrder {
                    last,
                    got: frame.sequence,
                });
            }
            if frame.timestamp_ns < self.last_timestamp_ns {
                return Err(Rejection::TimeBackward {
                    last_ns: self.last_timestamp_ns,
                    got_ns: frame.timestamp_ns,
                });
            }
            self.counts.lost += frame.sequence - last - 1;
            if frame.timestamp_ns - self.last_timestamp_ns > TIME_JUMP_NS {
                self.counts.time_jumps += 1;
            }
        }
        Ok(())
    }
}

/// What a stream did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StreamEvent<'a, T> {
    Frame(&'a T),
    /// A frame from the service's history, published before this receiver connected.
    History(&'a T),
    /// No frame for [`SOURCE_LOST_AFTER`].
    Lost,
    /// The publisher's process died (its node was cleaned up).
    Died,
    /// Frames arrive again after a loss (or for the first time).
    Live,
}

/// Why a stream loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamEnd {
    /// The handler asked to stop.
    Stopped,
    /// SIGINT or SIGTERM.
    Signal,
}

/// The handler of [`run_stream`] and the first error it or the stream raised.
struct Handler<F, E> {
    on: F,
    failure: Option<E>,
}

impl<F, E> Handler<F, E> {
    /// Calls the handler; true when the loop must end.
    fn call<T>(&mut self, event: StreamEvent<'_, T>) -> bool
    where
        F: FnMut(StreamEvent<'_, T>) -> Result<CallbackProgression, E>,
    {
        match (self.on)(event) {
            Ok(CallbackProgression::Continue) => false,
            Ok(CallbackProgression::Stop) => true,
            Err(e) => {
                self.failure.get_or_insert(e);
                true
            }
        }
    }

    /// Hands every waiting sample to the handler; true when the loop must end.
    fn drain<T: fmt::Debug + ZeroCopySend + Copy + 'static>(
        &mut self,
        sub: &StreamSubscriber<T>,
        live: &mut bool,
        history: bool,
    ) -> bool
    where
        F: FnMut(StreamEvent<'_, T>) -> Result<CallbackProgression, E>,
        E: From<IpcSetupError> + From<IpcFrameError>,
    {
        loop {
            match sub.receive() {
                Ok(Some(v)) => {
                    if !*live {
                        *live = true;
                        if self.call(StreamEvent::Live) {
                            return true;
                        }
                    }
                    let event = if history {
                        StreamEvent::History(&v)
                    } else {
                        StreamEvent::Frame(&v)
                    };
                    if self.call(event) {
                        return true;
                    }
                }
                Ok(None) => return false,
                Err(e) => {
                    self.failure.get_or_insert(e.into());
                    return true;
                }
            }
        }
    }
}

/// Blocks on `sub`'s listener (WaitSet with a deadline) and calls `on` for every
/// frame and every change of the source's state, until `on` returns
/// [`CallbackProgression::Stop`] or an error (returned as the loop's), or the process
/// is asked to terminate: by SIGINT or SIGTERM (iceoryx2's handling) when `stop` is
/// `None`, else by `stop` turning true (checked at least every [`SOURCE_LOST_AFTER`]).
pub fn run_stream<T, E>(
    node: &Node<ipc::Service>,
    sub: &StreamSubscriber<T>,
    stop: Option<&AtomicBool>,
    on: impl FnMut(StreamEvent<'_, T>) -> Result<CallbackProgression, E>,
) -> Result<StreamEnd, E>
where
    T: fmt::Debug + ZeroCopySend + Copy + 'static,
    E: From<IpcSetupError> + From<IpcFrameError>,
{
    let stop_requested = || stop.is_some_and(|s| s.load(Ordering::Relaxed));
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(if stop.is_some() {
            SignalHandlingMode::Disabled
        } else {
            SignalHandlingMode::HandleTerminationRequests
        })
        .create::<ipc::Service>()
        .map_err(IpcSetupError::WaitSet)?;
    let guard = waitset
        .attach_deadline(&sub.listener, SOURCE_LOST_AFTER)
        .map_err(IpcSetupError::Attach)?;
    let mut handler = Handler { on, failure: None };
    let mut live = false;
    let mut stopped = false;
    // Samples already waiting (history) come first.
    if handler.drain(sub, &mut live, true) {
        return handler.failure.map_or(Ok(StreamEnd::Stopped), Err);
    }
    let mut on_wake = |id: WaitSetAttachmentId<ipc::Service>| {
        if stop_requested() {
            return CallbackProgression::Stop;
        }
        let mut died = false;
        if id.has_event_from(&guard) {
            died = sub.drain_events().publisher_died;
        } else if id.has_missed_deadline(&guard) {
            if live {
                live = false;
                if handler.call(StreamEvent::Lost) {
                    stopped = true;
                    return CallbackProgression::Stop;
                }
            }
            crate::ipc::sweep_dead_nodes(node);
            died = sub.drain_events().publisher_died;
        }
        if died {
            live = false;
            if handler.call(StreamEvent::Died) {
                stopped = true;
                return CallbackProgression::Stop;
            }
        }
        if handler.drain(sub, &mut live, false) {
            stopped = true;
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    };
    // A wait interrupted by a signal that is not a termination request (SIGSTOP and
    // SIGCONT, a debugger attaching, SIGWINCH) is resumed; SIGINT and SIGTERM show up as
    // `TerminationRequest` on the next call when iceoryx2 handles them.
    let result = loop {
        match waitset.wait_and_process(&mut on_wake) {
            Ok(WaitSetRunResult::Interrupt) if !stop_requested() => continue,
            other => break other,
        }
    };
    if let Some(e) = handler.failure {
        return Err(e);
    }
    match result {
        _ if stop_requested() => Ok(StreamEnd::Signal),
        _ if stopped => Ok(StreamEnd::Stopped),
        Ok(_) => Ok(StreamEnd::Signal),
        Err(e) => Err(IpcFrameError::Wait(e).into()),
    }
}

/// How often [`run_gateway_stream`] checks its subject for a lost source.
const GATEWAY_LOST_CHECK: std::time::Duration = std::time::Duration::from_millis(50);

/// As [`run_stream`] for one subject of a gateway's topic (every subject in each
/// sample): the subject's frames in order, [`StreamEvent::Lost`] when none came for
/// [`SOURCE_LOST_AFTER`] (checked every 50 ms), [`StreamEvent::Died`] when a publisher
/// of the topic died after the subject's frames stopped. A gateway keeps no history. Ends on
/// SIGINT or SIGTERM.
pub fn run_gateway_stream<T, E>(
    node: &Node<ipc::Service>,
    sub: &GatewaySubscriber<T>,
    subject: u32,
    on: impl FnMut(StreamEvent<'_, T>) -> Result<CallbackProgression, E>,
) -> Result<StreamEnd, E>
where
    T: Message,
    E: From<IpcSetupError> + From<IpcFrameError>,
{
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(IpcSetupError::WaitSet)?;
    let _notified = waitset
        .attach_notification(&sub.listener)
        .map_err(IpcSetupError::Attach)?;
    let tick = waitset
        .attach_interval(GATEWAY_LOST_CHECK)
        .map_err(IpcSetupError::Attach)?;
    let mut handler = Handler { on, failure: None };
    let (mut live, mut seen, mut stopped) = (false, false, false);
    let mut last_ns = 0;
    // A publisher died and the subject has not had a frame since.
    let mut death_pending = false;
    let mut on_wake = |id: WaitSetAttachmentId<ipc::Service>| {
        let died = sub.drain_events();
        let mut frames = 0;
        loop {
            let slice = match sub.receive() {
                Ok(Some(slice)) => slice,
                Ok(None) => break,
                Err(e) => {
                    handler.failure.get_or_insert(e.into());
                    stopped = true;
                    return CallbackProgression::Stop;
                }
            };
            for v in slice.values().iter().filter(|v| v.subject() == subject) {
                last_ns = crate::support::clock::monotonic_ns();
                seen = true;
                frames += 1;
                if !live {
                    live = true;
                    if handler.call::<T>(StreamEvent::Live) {
                        stopped = true;
                        return CallbackProgression::Stop;
                    }
                }
                if handler.call(StreamEvent::Frame(v)) {
                    stopped = true;
                    return CallbackProgression::Stop;
                }
            }
        }
        // Frames after a death reported in an earlier wake: it was another subject's
        // publisher (frames taken in the same wake may predate the death).
        if died {
            death_pending = true;
        } else if frames > 0 {
            death_pending = false;
        }
        let silent_ns = crate::support::clock::monotonic_ns().saturating_sub(last_ns);
        if id.has_event_from(&tick) && live && silent_ns > SOURCE_LOST_AFTER.as_nanos() as u64 {
            live = false;
            if handler.call::<T>(StreamEvent::Lost) {
                stopped = true;
                return CallbackProgression::Stop;
            }
            crate::ipc::sweep_dead_nodes(node);
            death_pending |= sub.drain_events();
        }
        if death_pending && seen && silent_ns > GATEWAY_LOST_CHECK.as_nanos() as u64 {
            death_pending = false;
            live = false;
            if handler.call::<T>(StreamEvent::Died) {
                stopped = true;
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    };
    let result = loop {
        match waitset.wait_and_process(&mut on_wake) {
            Ok(WaitSetRunResult::Interrupt) => continue,
            other => break other,
        }
    };
    if let Some(e) = handler.failure {
        return Err(e);
    }
    match result {
        _ if stopped => Ok(StreamEnd::Stopped),
        Ok(_) => Ok(StreamEnd::Signal),
        Err(e) => Err(IpcFrameError::Wait(e).into()),
    }
}
