//! One character's datagrams → complete samples, in sample-counter order.
//!
//! MVN splits a sample into datagrams (index in the low 7 bits of the datagram
//! counter, bit 7 on the last one). A [`Window`] collects them per sample in a ring of
//! [`RING`] slots and releases samples in order:
//!
//! - a completed sample that is the next expected one goes out at once (no latency
//!   added to a stream in order);
//! - while a sample is missing, later complete samples are held until the window
//!   passes: a datagram of a sample [`REORDER_SAMPLES`] or more past the missing one
//!   arrives, or a held sample has waited [`REORDER_NS`]. The missing sample is then
//!   given up (counted lost, with its missing datagrams: the indices not received, or
//!   for a sample never seen the character's usual datagrams per sample) and the held
//!   ones go out. 4 samples are 17 ms at MVN's 240 Hz, 67 ms at 60 Hz, so the 50 ms
//!   bound applies at low rates: a gap delays what follows it by at most ~50 ms;
//! - a datagram of a sample already published or given up is dropped and counted
//!   (a duplicate if its index was received, else late);
//! - a datagram arriving after a later datagram of the character is counted
//!   out-of-order (whether or not it still completes its sample).
//!
//! Sequence numbers count samples from the character's first sample counter (u32
//! wrap-around handled by distances), so gaps in them are lost samples. A sample
//! counter far from the expected one ([`FAR_BEHIND`], [`FAR_AHEAD`]) is dropped and
//! counted, unless the character was silent for [`RESTART_SILENCE_NS`] or
//! [`RESTART_AFTER`] such datagrams arrive in a row: then the sender restarted, and
//! the sequence continues from where it was.
//!
//! Nothing here allocates: the ring and each sample's values are fixed-size.

use ergostream_proto::N_SENSORS;

use super::datagram::{Datagram, TYPE_TRACKER_KINEMATICS};
use crate::model::mvn::site_of_segment;

/// Slots of the ring: samples in progress or held, and the recent past (for telling
/// duplicates and late datagrams apart).
pub const RING: usize = 16;
const RING_I64: i64 = RING as i64;
/// A missing sample is given up once a datagram of the sample this many past it
/// arrives.
pub const REORDER_SAMPLES: u64 = 4;
/// ... or once a complete sample behind it has been held this long, ns.
pub const REORDER_NS: u64 = 50_000_000;
/// Samples behind the expected one beyond which a counter is a jump, not a late
/// datagram.
pub const FAR_BEHIND: i64 = 1000;
/// Samples ahead beyond which a counter is a jump, not a gap (7 min at 240 Hz).
pub const FAR_AHEAD: i64 = 100_000;
/// A character silent this long restarts at any sample counter, ns.
pub const RESTART_SILENCE_NS: u64 = 1_000_000_000;
/// Jumped datagrams in a row after which the character restarts there.
pub const RESTART_AFTER: u32 = 8;
/// Samples ahead of the expected one beyond which a sample is a stray until the stream
/// continues from it: a gap this long is no reordering.
pub const STRAY_AHEAD: i64 = 2 * RING_I64;
/// Later samples, each within [`RING`] of the one before, that make a stray the
/// stream's new position (a real jump: it costs these samples, counted as strays).
pub const STRAY_CONFIRM: u32 = 3;

/// One sample's values as gathered from its datagrams.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Sender's time code, ms.
    pub time_code_ms: u32,
    /// CLOCK_MONOTONIC when its first datagram arrived, ns.
    pub arrival_ns: u64,
    /// The message type it came in (02 or 23).
    pub message_type: u8,
    /// Sites present (bit: `SensorSite` index).
    pub sites: u32,
    /// Per site: (re, i, j, k), sensor or segment → global.
    pub orientation_wxyz: [[f32; 4]; N_SENSORS],
    /// Per site, type 23: free acceleration, global frame, m/s².
    pub free_acc: [[f32; 3]; N_SENSORS],
    /// Restarts of the sender before this sample (samples of different epochs are
    /// not neighbours, whatever their sequence numbers).
    pub epoch: u64,
    /// MVN segment ids seen (bit = id).
    segments: u128,
}

/// A sample before any datagram: identity orientations, no sites.
const EMPTY_SAMPLE: Sample = Sample {
    time_code_ms: 0,
    arrival_ns: 0,
    message_type: 0,
    sites: 0,
    orientation_wxyz: [[1.0, 0.0, 0.0, 0.0]; N_SENSORS],
    free_acc: [[0.0; 3]; N_SENSORS],
    epoch: 0,
    segments: 0,
};

impl Default for Sample {
    fn default() -> Self {
        EMPTY_SAMPLE
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Empty,
    Assembling,
    Complete,
    Published,
    GivenUp,
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    seq: u64,
    state: State,
    /// Datagram indices received (bit = index).
    received: u128,
    /// Datagrams in the sample, once its last one arrived.
    total: Option<u8>,
    completed_ns: u64,
    sample: Sample,
}

const EMPTY: Slot = Slot {
    seq: u64::MAX,
    state: State::Empty,
    received: 0,
    total: None,
    completed_ns: 0,
    sample: EMPTY_SAMPLE,
};

/// What one character's window counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct WindowCounts {
    pub samples_published: u64,
    pub samples_lost: u64,
    pub datagrams_lost: u64,
    pub duplicates: u64,
    pub out_of_order: u64,
    pub late: u64,
    /// Segment-pose datagrams arriving for a sample already gathered from tracker
    /// datagrams (or published from the other type).
    pub other_source: u64,
    /// Datagrams dropped because their sample counter jumped ([`FAR_BEHIND`], [`FAR_AHEAD`]).
    pub counter_jumps: u64,
    /// Datagrams of samples far ahead ([`STRAY_AHEAD`]) that the stream did not
    /// continue from (or not yet: [`STRAY_CONFIRM`]): dropped.
    pub strays: u64,
    pub restarts: u64,
}

/// What a datagram did to the window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Taken into its sample.
    Taken,
    Duplicate,
    Late,
    OtherSource,
    /// A sample counter far from the expected one: dropped.
    Jump {
        expected: u32,
    },
    /// A sample far ahead of the stream, which has not continued from it: dropped.
    Stray {
        expected: u32,
    },
    /// The datagram repeats a segment an earlier datagram of its sample gave.
    SegmentTwice {
        id: i32,
    },
    /// The sender restarted (silence, or jumps in a row); the datagram was taken.
    Restarted {
        from: u32,
    },
}

/// One character's reassembly and reorder window.
#[derive(Debug, Clone)]
pub struct Window {
    slots: [Slot; RING],
    /// Next sequence number to release.
    next: u64,
    /// Sample counter that maps to sequence 0 (None before the first datagram).
    base: Option<u32>,
    /// Highest sequence any datagram belonged to.
    newest: u64,
    /// Latest (sequence, index) received, for counting out-of-order datagrams.
    max_key: (u64, u8),
    /// Datagrams per sample, from the last complete one.
    usual: u8,
    last_arrival_ns: u64,
    jumps_in_a_row: u32,
    /// The newest sample counter of a stray run and the later samples seen in it.
    stray: Option<(u32, u32)>,
    pub counts: WindowCounts,
}

impl Default for Window {
    fn default() -> Self {
        Window {
            slots: [EMPTY; RING],
            next: 0,
            base: None,
            newest: 0,
            max_key: (0, 0),
            usual: 1,
            last_arrival_ns: 0,
            jumps_in_a_row: 0,
            stray: None,
            counts: WindowCounts::default(),
        }
    }
}

fn slot_of(seq: u64) -> usize {
    (seq % RING as u64) as usize
}

impl Window {
    /// Whether any sample is in progress or held.
    pub fn pending(&self) -> bool {
        self.slots
            .iter()
            .any(|s| s.seq >= self.next && matches!(s.state, State::Assembling | State::Complete))
    }

    /// Takes one checked datagram (types 02 and 23) that arrived at `now_ns`; samples
    /// that can go out are handed to `out` (sequence, values) in order.
    pub fn datagram(&mut self, d: &Datagram<'_>, now_ns: u64, out: &mut impl FnMut(u64, &Sample)) -> Outcome {
        let h = d.header;
        let mut outcome = Outcome::Taken;
        let Some(base) = self.base else {
            self.base = Some(h.sample_counter);
            self.last_arrival_ns = now_ns;
            return self.insert(0, d, now_ns, out);
        };
        let expected = base.wrapping_add(self.next as u32);
        let distance = i64::from(h.sample_counter.wrapping_sub(expected) as i32);
        let silent = now_ns.saturating_sub(self.last_arrival_ns) >= RESTART_SILENCE_NS;
        if (STRAY_AHEAD + 1..=FAR_AHEAD).contains(&distance) && !silent {
            if self.stray_continues(h.sample_counter) {
                self.stray = None;
            } else {
                self.counts.strays += 1;
                return Outcome::Stray { expected };
            }
        } else if distance <= STRAY_AHEAD {
            self.stray = None;
        }
        if !(-FAR_BEHIND..=FAR_AHEAD).contains(&distance) {
            self.jumps_in_a_row += 1;
            if !silent && self.jumps_in_a_row < RESTART_AFTER {
                self.counts.counter_jumps += 1;
                return Outcome::Jump { expected };
            }
            // The sender restarted: what is pending is lost, the sequence goes on.
            self.flush(out);
            self.base = Some(h.sample_counter.wrapping_sub(self.next as u32));
            self.counts.restarts += 1;
            self.max_key = (self.next, 0);
            outcome = Outcome::Restarted { from: expected };
        }
        self.jumps_in_a_row = 0;
        self.last_arrival_ns = now_ns;
        let base = self.base.unwrap_or(h.sample_counter);
        let distance = i64::from(h.sample_counter.wrapping_sub(base.wrapping_add(self.next as u32)) as i32);
        let Some(seq) = self.next.checked_add_signed(distance) else {
            self.counts.late += 1;
            return Outcome::Late;
        };
        let taken = self.insert(seq, d, now_ns, out);
        match outcome {
            Outcome::Restarted { .. } => outcome,
            _ => taken,
        }
    }

    /// Whether a sample far ahead, at `counter`, continues a stray run long enough to be
    /// the stream's new position; otherwise it starts or extends the run.
    fn stray_continues(&mut self, counter: u32) -> bool {
        let (newest, later) = match self.stray {
            Some((newest, later)) => {
                let step = i64::from(counter.wrapping_sub(newest) as i32);
                match step {
                    0 => (newest, later),
                    1..=RING_I64 => (counter, later + 1),
                    _ => (counter, 0),
                }
            }
            None => (counter, 0),
        };
        self.stray = Some((newest, later));
        later >= STRAY_CONFIRM
    }

    fn insert(
        &mut self,
        seq: u64,
        d: &Datagram<'_>,
        now_ns: u64,
        out: &mut impl FnMut(u64, &Sample),
    ) -> Outcome {
        let h = d.header;
        let bit = 1u128 << h.index;
        if seq < self.next {
            let slot = &self.slots[slot_of(seq)];
            let outcome = if slot.seq != seq {
                Outcome::Late
            } else if slot.sample.message_type != h.message_type {
                Outcome::OtherSource
            } else if slot.received & bit != 0 {
                Outcome::Duplicate
            } else {
                Outcome::Late
            };
            match outcome {
                Outcome::Late => {
                    self.counts.late += 1;
                    self.counts.out_of_order += 1;
                }
                Outcome::Duplicate => self.counts.duplicates += 1,
                _ => self.counts.other_source += 1,
            }
            return outcome;
        }
        // Make room: samples too far behind this one are given up.
        while seq >= self.next + RING as u64 {
            if seq - self.next > 2 * RING as u64 && !self.pending() {
                // Nothing in progress: the whole stretch before `seq` is missing.
                let skipped = seq - self.next - (RING as u64 - 1);
                self.counts.samples_lost += skipped;
                self.counts.datagrams_lost += skipped * u64::from(self.usual);
                self.next += skipped;
                continue;
            }
            self.give_up(out);
        }
        let slot = &mut self.slots[slot_of(seq)];
        let fresh = slot.seq != seq || slot.state == State::Empty;
        if fresh {
            *slot = EMPTY;
            slot.seq = seq;
            slot.state = State::Assembling;
            slot.sample.message_type = h.message_type;
            slot.sample.time_code_ms = h.time_code_ms;
            slot.sample.arrival_ns = now_ns;
            slot.sample.epoch = self.counts.restarts;
        } else if slot.sample.message_type != h.message_type {
            if h.message_type != TYPE_TRACKER_KINEMATICS {
                self.counts.other_source += 1;
                return Outcome::OtherSource;
            }
            // Trackers supersede a pose sample in progress (the source switched).
            *slot = EMPTY;
            slot.seq = seq;
            slot.state = State::Assembling;
            slot.sample.message_type = h.message_type;
            slot.sample.time_code_ms = h.time_code_ms;
            slot.sample.arrival_ns = now_ns;
            slot.sample.epoch = self.counts.restarts;
        } else if slot.received & bit != 0 {
            self.counts.duplicates += 1;
            return Outcome::Duplicate;
        }
        let mut segments = 0u128;
        for item in d.items() {
            segments |= 1u128 << item.segment;
        }
        if let Some(item) = d
            .items()
            .find(|i| slot.sample.segments & (1u128 << i.segment) != 0)
        {
            return Outcome::SegmentTwice { id: item.segment };
        }
        let key = (seq, h.index);
        if key < self.max_key {
            self.counts.out_of_order += 1;
        } else {
            self.max_key = key;
        }
        self.newest = self.newest.max(seq);
        slot.sample.segments |= segments;
        for item in d.items() {
            if let Some(site) = site_of_segment(item.segment) {
                let i = site as usize;
                slot.sample.sites |= 1 << i;
                slot.sample.orientation_wxyz[i] = item.orientation_wxyz;
                slot.sample.free_acc[i] = item.free_acc.unwrap_or_default();
            }
        }
        slot.received |= bit;
        if h.last {
            slot.total = Some(h.index + 1);
        }
        if let Some(total) = slot.total {
            let all = if total >= 128 {
                u128::MAX
            } else {
                (1u128 << total) - 1
            };
            if slot.received & all == all && slot.state == State::Assembling {
                slot.state = State::Complete;
                slot.completed_ns = now_ns;
                self.usual = total;
            }
        }
        self.release(now_ns, out);
        Outcome::Taken
    }

    /// Gives up the missing sample at `next` (lost), then releases what follows.
    fn give_up(&mut self, out: &mut impl FnMut(u64, &Sample)) {
        let next = self.next;
        let usual = u32::from(self.usual);
        let slot = &mut self.slots[slot_of(next)];
        if slot.seq == next && slot.state == State::Assembling {
            let highest = 128 - slot.received.leading_zeros();
            let total = match slot.total {
                Some(t) => u32::from(t),
                None => usual.max(highest + 1),
            };
            self.counts.datagrams_lost += u64::from(total.saturating_sub(slot.received.count_ones()));
        } else if slot.seq == next && slot.state == State::Complete {
            // Not missing after all.
            slot.state = State::Published;
            self.counts.samples_published += 1;
            out(next, &slot.sample);
            self.next += 1;
            return;
        } else {
            *slot = EMPTY;
            slot.seq = next;
            self.counts.datagrams_lost += u64::from(usual);
        }
        slot.state = State::GivenUp;
        self.counts.samples_lost += 1;
        self.next += 1;
    }

    /// Releases complete samples from `next` on, giving up missing ones once the
    /// window has passed them.
    fn release(&mut self, now_ns: u64, out: &mut impl FnMut(u64, &Sample)) {
        loop {
            let slot = &mut self.slots[slot_of(self.next)];
            if slot.seq == self.next && slot.state == State::Complete {
                slot.state = State::Published;
                self.counts.samples_published += 1;
                out(self.next, &slot.sample);
                self.next += 1;
                continue;
            }
            if !self.window_passed(now_ns) {
                return;
            }
            self.give_up(out);
        }
    }

    fn window_passed(&self, now_ns: u64) -> bool {
        if self.newest >= self.next + REORDER_SAMPLES {
            return true;
        }
        self.slots.iter().any(|s| {
            s.seq > self.next
                && s.state == State::Complete
                && now_ns.saturating_sub(s.completed_ns) >= REORDER_NS
        })
    }

    /// Releases what time allows (held samples past [`REORDER_NS`]).
    pub fn tick(&mut self, now_ns: u64, out: &mut impl FnMut(u64, &Sample)) {
        if self.pending() {
            self.release(now_ns, out);
        }
    }

    /// The stream ends: complete samples go out in order, incomplete ones are lost.
    pub fn flush(&mut self, out: &mut impl FnMut(u64, &Sample)) {
        while self.pending() {
            self.give_up(out);
        }
    }

    /// Datagrams per sample of the last complete sample.
    pub fn usual_datagrams(&self) -> u8 {
        self.usual
    }
}
