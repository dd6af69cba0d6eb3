//! MVN datagrams → `ImuFrame`s, without IPC: subject mapping, the choice between
//! tracker and segment data, reassembly ([`Window`]), derived rates and the counters.

use std::collections::BTreeMap;
use std::net::SocketAddr;

use ergostream_proto::{status, ImuFrame, ImuSample, N_SENSORS};
use nalgebra::{Quaternion, UnitQuaternion};

use super::datagram::{parse, Reason, TYPE_TRACKER_KINEMATICS};
use super::reassembly::{Outcome, Sample, Window, WindowCounts, RING};

/// Which MVN data becomes our sensors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DataChoice {
    /// Per character: tracker data (type 23) while that character has sent any within
    /// [`TRACKER_FRESH_NS`], else segment orientations (type 02).
    #[default]
    Auto,
    /// Type 23 only.
    Trackers,
    /// Type 02 only: each segment's orientation as a sensor aligned with its segment
    /// (calibration then finds identity mountings); no free acceleration.
    Segments,
}

/// How long one type-23 datagram keeps a character on tracker data (`Auto`), ns.
pub const TRACKER_FRESH_NS: u64 = 1_000_000_000;

/// Which subject each MVN character (`character id`, header byte 16) publishes as.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Subjects {
    /// Character c is subject N + c.
    Offset(u32),
    /// Listed characters only; datagrams of others are counted and dropped.
    Map(Vec<(u8, u32)>),
}

impl Subjects {
    fn table(&self) -> [Option<u32>; 256] {
        let mut t = [None; 256];
        match self {
            Subjects::Offset(n) => {
                for (c, slot) in t.iter_mut().enumerate() {
                    *slot = n.checked_add(c as u32);
                }
            }
            Subjects::Map(pairs) => {
                for &(c, s) in pairs {
                    t[usize::from(c)] = Some(s);
                }
            }
        }
        t
    }
}

/// A frame ready to publish.
#[derive(Debug, Clone, Copy)]
pub struct Ready {
    pub character: u8,
    pub subject: u32,
    pub frame: ImuFrame,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    Trackers,
    Segments,
}

impl Source {
    fn name(self) -> &'static str {
        match self {
            Source::Trackers => "trackers (type 23)",
            Source::Segments => "segments (type 02)",
        }
    }
}

/// The previous published sample of a character, for backward-difference rates.
#[derive(Debug, Clone, Copy)]
struct Previous {
    seq: u64,
    epoch: u64,
    time_code_ms: u32,
    sites: u32,
    orientation_wxyz: [[f32; 4]; N_SENSORS],
}

#[derive(Debug, Clone, Copy, Default)]
struct Rates {
    previous: Option<Previous>,
    /// (sequence, time code, epoch) of the sample the mean period is measured from.
    period_from: Option<(u64, u32, u64)>,
}

impl Rates {
    /// Fills `frame`'s rates from the previous sample (`status::GYRO_DERIVED` on every
    /// sample): the rotation vector between the two orientations, sensor frame, over
    /// the mean sample period of the stream from its time codes (MVN's time codes
    /// are whole ms: 4 or 5 ms at 240 Hz, too coarse for one pair). Zero for the
    /// first sample, after a lost sample (a gap of 2 periods or more), a restart, or
    /// time codes that do not advance by 1 ms to 1 s.
    fn derive(&mut self, seq: u64, s: &Sample, frame: &mut ImuFrame) {
        let period_from = match self.period_from {
            Some((q, tc, epoch)) if epoch == s.epoch && s.time_code_ms.wrapping_sub(tc) as i32 >= 0 => {
                (q, tc)
            }
            _ => {
                self.period_from = Some((seq, s.time_code_ms, s.epoch));
                (seq, s.time_code_ms)
            }
        };
        let period_s = if seq > period_from.0 {
            f64::from(s.time_code_ms.wrapping_sub(period_from.1)) * 1e-3 / (seq - period_from.0) as f64
        } else {
            0.0
        };
        let neighbour = self.previous.filter(|p| {
            let dt = s.time_code_ms.wrapping_sub(p.time_code_ms);
            p.epoch == s.epoch && p.seq + 1 == seq && (1..=1000).contains(&dt) && period_s > 0.0
        });
        for i in 0..N_SENSORS {
            if s.sites & (1 << i) == 0 {
                continue;
            }
            let sample = &mut frame.samples[i];
            sample.status |= status::GYRO_DERIVED;
            if let Some(p) = neighbour.filter(|p| p.sites & (1 << i) != 0) {
                let q = |v: [f32; 4]| {
                    let [w, x, y, z] = v.map(f64::from);
                    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
                };
                let w =
                    (q(p.orientation_wxyz[i]).inverse() * q(s.orientation_wxyz[i])).scaled_axis() / period_s;
                sample.gyro_sensor = [w.x as f32, w.y as f32, w.z as f32];
            }
        }
        self.previous = Some(Previous {
            seq,
            epoch: s.epoch,
            time_code_ms: s.time_code_ms,
            sites: s.sites,
            orientation_wxyz: s.orientation_wxyz,
        });
    }
}

#[derive(Debug, Clone)]
struct Character {
    subject: u32,
    window: Window,
    datagrams: u64,
    source: Option<Source>,
    last_tracker_ns: Option<u64>,
    rates: Rates,
}

/// Counts of one character in the summary.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct CharacterSummary {
    pub character: u8,
    pub subject: u32,
    pub datagrams: u64,
    pub source: Option<&'static str>,
    pub datagrams_per_sample: u8,
    #[serde(flatten)]
    pub counts: WindowCounts,
}

/// Every counter of a bridge (printed as one JSON line when it stops).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Summary {
    /// Datagrams received (the number logs call a datagram by).
    pub datagrams: u64,
    /// Datagrams dropped as malformed, and by reason.
    pub garbage: u64,
    pub garbage_by_reason: BTreeMap<&'static str, u64>,
    /// Valid datagrams of message types not read (01, 20, 24, 25, ...).
    pub ignored_types: u64,
    /// Valid type 02/23 datagrams not used: the other data was chosen.
    pub ignored_source: u64,
    /// Datagrams of characters without a subject, and how many such characters.
    pub unmapped: u64,
    pub unmapped_characters: u64,
    pub source_switches: u64,
    /// Sums over the characters.
    pub samples_published: u64,
    pub samples_lost: u64,
    pub datagrams_lost: u64,
    pub duplicates: u64,
    pub out_of_order: u64,
    pub late: u64,
    pub counter_jumps: u64,
    pub strays: u64,
    pub restarts: u64,
    /// Frames the IPC refused (set by the UDP loop).
    pub publish_errors: u64,
    /// Frames dropped for values beyond the plausibility bounds
    /// ([`ergostream_proto::plausible`]; set by the UDP loop).
    pub implausible: u64,
    pub characters: Vec<CharacterSummary>,
}

/// Logs the first few of a kind, then every 1000th.
fn worth_logging(count: u64) -> bool {
    count <= 5 || count.is_multiple_of(1000)
}

/// The bridge's state: one [`Window`] per character, fixed-size, made when the
/// character first appears; nothing allocates per datagram after that.
pub struct Bridge {
    subjects: [Option<u32>; 256],
    data: DataChoice,
    characters: Vec<Option<Box<Character>>>,
    /// Characters seen, in order of appearance.
    active: Vec<u8>,
    ready: Vec<Ready>,
    datagrams: u64,
    garbage: [u64; Reason::ALL.len()],
    ignored_types: u64,
    ignored_source: u64,
    unmapped: u64,
    unmapped_seen: [bool; 256],
    source_switches: u64,
}

impl Bridge {
    pub fn new(subjects: &Subjects, data: DataChoice) -> Self {
        Bridge {
            subjects: subjects.table(),
            data,
            characters: (0..256).map(|_| None).collect(),
            active: Vec::with_capacity(256),
            ready: Vec::with_capacity(4 * RING),
            datagrams: 0,
            garbage: [0; Reason::ALL.len()],
            ignored_types: 0,
            ignored_source: 0,
            unmapped: 0,
            unmapped_seen: [false; 256],
            source_switches: 0,
        }
    }

    fn count_garbage(
        &mut self,
        n: u64,
        peer: Option<SocketAddr>,
        reason: Reason,
        what: &dyn std::fmt::Display,
    ) {
        let k = Reason::ALL.iter().position(|r| *r == reason).unwrap_or(0);
        self.garbage[k] += 1;
        if worth_logging(self.garbage[k]) {
            let from = peer.map(|p| format!(" from {p}")).unwrap_or_default();
            tracing::warn!(
                "datagram {n}{from}: {what}; dropped ({} {} so far)",
                self.garbage[k],
                reason.name()
            );
        }
    }

    /// Takes one datagram received at `now_ns` (CLOCK_MONOTONIC); frames it completes
    /// are then in [`Self::ready`]. Bad bytes are counted and logged, never fatal.
    pub fn datagram(&mut self, bytes: &[u8], now_ns: u64, peer: Option<SocketAddr>) {
        self.datagrams += 1;
        let n = self.datagrams;
        let d = match parse(bytes) {
            Ok(d) => d,
            Err(e) => return self.count_garbage(n, peer, e.reason(), &e),
        };
        let h = d.header;
        if !d.has_items() {
            self.ignored_types += 1;
            return;
        }
        let Some(subject) = self.subjects[usize::from(h.character)] else {
            self.unmapped += 1;
            if !std::mem::replace(&mut self.unmapped_seen[usize::from(h.character)], true) {
                tracing::warn!(
                    "datagram {n}: byte 16 (character id): character {} has no subject (see --subject); its datagrams are dropped",
                    h.character
                );
            }
            return;
        };
        let slot = &mut self.characters[usize::from(h.character)];
        if slot.is_none() {
            self.active.push(h.character);
            *slot = Some(Box::new(Character {
                subject,
                window: Window::default(),
                datagrams: 0,
                source: None,
                last_tracker_ns: None,
                rates: Rates::default(),
            }));
        }
        let Some(c) = slot.as_deref_mut() else { return };
        c.datagrams += 1;
        let tracker = h.message_type == TYPE_TRACKER_KINEMATICS;
        if tracker {
            c.last_tracker_ns = Some(now_ns);
        }
        let used = match self.data {
            DataChoice::Trackers => tracker,
            DataChoice::Segments => !tracker,
            DataChoice::Auto => {
                tracker
                    || c.last_tracker_ns
                        .is_none_or(|t| now_ns.saturating_sub(t) >= TRACKER_FRESH_NS)
            }
        };
        if !used {
            self.ignored_source += 1;
            return;
        }
        let source = if tracker {
            Source::Trackers
        } else {
            Source::Segments
        };
        if c.source != Some(source) {
            if let Some(old) = c.source {
                self.source_switches += 1;
                tracing::info!(
                    "character {} (subject {subject}): {} from datagram {n} on, instead of {}",
                    h.character,
                    source.name(),
                    old.name()
                );
            } else {
                tracing::info!(
                    "character {} (subject {subject}): {} from datagram {n} on",
                    h.character,
                    source.name()
                );
            }
            c.source = Some(source);
        }
        let character = h.character;
        let Character { window, rates, .. } = c;
        let ready = &mut self.ready;
        let outcome = window.datagram(&d, now_ns, &mut |seq, s| {
            ready.push(frame_of(character, subject, seq, s, rates));
        });
        match outcome {
            Outcome::SegmentTwice { id } => self.count_garbage(
                n,
                peer,
                Reason::SegmentTwice,
                &format_args!(
                    "bytes 24.. (segment id): segment {id} already came in another datagram of sample counter {}",
                    h.sample_counter
                ),
            ),
            Outcome::Jump { expected } => {
                let jumps = window.counts.counter_jumps;
                if worth_logging(jumps) {
                    tracing::warn!(
                        "datagram {n}: bytes 6-9 (sample counter): {} for character {character}, where {expected} was expected; dropped ({jumps} so far)",
                        h.sample_counter
                    );
                }
            }
            Outcome::Stray { expected } => {
                let strays = window.counts.strays;
                if worth_logging(strays) {
                    tracing::warn!(
                        "datagram {n}: bytes 6-9 (sample counter): {} for character {character}, far ahead of {expected}, and the stream has not continued from it; dropped as a stray ({strays} so far)",
                        h.sample_counter
                    );
                }
            }
            Outcome::Restarted { from } => tracing::info!(
                "datagram {n}: character {character} restarted at sample counter {} (expected {from}); the sequence goes on",
                h.sample_counter
            ),
            Outcome::Duplicate if worth_logging(window.counts.duplicates) => tracing::warn!(
                "datagram {n}: bytes 6-10 (sample counter {}, datagram {}) of character {character}: received before; dropped ({} duplicates so far)",
                h.sample_counter,
                h.index,
                window.counts.duplicates
            ),
            Outcome::Late if worth_logging(window.counts.late) => tracing::warn!(
                "datagram {n}: bytes 6-10 (sample counter {}, datagram {}) of character {character}: its sample was given up; dropped ({} late so far)",
                h.sample_counter,
                h.index,
                window.counts.late
            ),
            _ => {}
        }
    }

    /// Releases samples held past the reorder window's time bound.
    pub fn tick(&mut self, now_ns: u64) {
        for &character in &self.active {
            if let Some(c) = self.characters[usize::from(character)].as_deref_mut() {
                let (subject, rates, ready) = (c.subject, &mut c.rates, &mut self.ready);
                c.window.tick(now_ns, &mut |seq, s| {
                    ready.push(frame_of(character, subject, seq, s, rates));
                });
            }
        }
    }

    /// The stream ends: held samples go out, incomplete ones count as lost.
    pub fn finish(&mut self) {
        for &character in &self.active {
            if let Some(c) = self.characters[usize::from(character)].as_deref_mut() {
                let (subject, rates, ready) = (c.subject, &mut c.rates, &mut self.ready);
                c.window.flush(&mut |seq, s| {
                    ready.push(frame_of(character, subject, seq, s, rates));
                });
            }
        }
    }

    /// Frames ready to publish, in order per character; drained by the caller.
    pub fn ready(&mut self) -> std::vec::Drain<'_, Ready> {
        self.ready.drain(..)
    }

    pub fn summary(&self) -> Summary {
        let characters: Vec<CharacterSummary> = self
            .active
            .iter()
            .filter_map(|&id| {
                let c = self.characters[usize::from(id)].as_deref()?;
                Some(CharacterSummary {
                    character: id,
                    subject: c.subject,
                    datagrams: c.datagrams,
                    source: c.source.map(Source::name),
                    datagrams_per_sample: c.window.usual_datagrams(),
                    counts: c.window.counts,
                })
            })
            .collect();
        let sum = |f: fn(&WindowCounts) -> u64| characters.iter().map(|c| f(&c.counts)).sum::<u64>();
        Summary {
            datagrams: self.datagrams,
            garbage: self.garbage.iter().sum(),
            garbage_by_reason: Reason::ALL
                .iter()
                .zip(self.garbage)
                .map(|(r, n)| (r.name(), n))
                .collect(),
            ignored_types: self.ignored_types,
            ignored_source: self.ignored_source + sum(|c| c.other_source),
            unmapped: self.unmapped,
            unmapped_characters: self.unmapped_seen.iter().filter(|s| **s).count() as u64,
            source_switches: self.source_switches,
            samples_published: sum(|c| c.samples_published),
            samples_lost: sum(|c| c.samples_lost),
            datagrams_lost: sum(|c| c.datagrams_lost),
            duplicates: sum(|c| c.duplicates),
            out_of_order: sum(|c| c.out_of_order),
            late: sum(|c| c.late),
            counter_jumps: sum(|c| c.counter_jumps),
            strays: sum(|c| c.strays),
            restarts: sum(|c| c.restarts),
            publish_errors: 0,
            implausible: 0,
            characters,
        }
    }

    /// The counters as one line for the periodic log.
    pub fn status_line(&self) -> String {
        let s = self.summary();
        format!(
            "{} datagrams: {} samples published, {} lost ({} datagrams), {} garbage, {} duplicates, {} out of order, {} late, {} strays, {} ignored; {} characters",
            s.datagrams,
            s.samples_published,
            s.samples_lost,
            s.datagrams_lost,
            s.garbage,
            s.duplicates,
            s.out_of_order,
            s.late,
            s.strays,
            s.ignored_types + s.ignored_source + s.unmapped,
            s.characters.len()
        )
    }
}

/// The frame of one sample: its sites, orientations, free acceleration (type 23; zero
/// and `NO_FREE_ACC` from type 02), derived rates.
fn frame_of(character: u8, subject: u32, seq: u64, s: &Sample, rates: &mut Rates) -> Ready {
    let mut frame = ImuFrame {
        sequence: seq,
        timestamp_ns: s.arrival_ns,
        subject_id: subject,
        valid_mask: s.sites,
        samples: [ImuSample::default(); N_SENSORS],
    };
    for i in 0..N_SENSORS {
        if s.sites & (1 << i) == 0 {
            continue;
        }
        let out = &mut frame.samples[i];
        out.orientation_wxyz = s.orientation_wxyz[i];
        if s.message_type == TYPE_TRACKER_KINEMATICS {
            out.free_acc_world = s.free_acc[i];
        } else {
            out.status |= status::NO_FREE_ACC;
        }
    }
    rates.derive(seq, s, &mut frame);
    Ready {
        character,
        subject,
        frame,
    }
}
