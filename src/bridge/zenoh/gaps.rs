//! Loss and order at the receiving bridge: per subject of a topic, the hop sequence
//! (the sending bridge's counter per key: frames lost between the two bridges) and,
//! for streams, the frame's own sequence (frames lost anywhere from the source on).

use ahash::AHashMap;

/// What one arrival showed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// The first frame of this subject since the bridge started.
    First,
    InOrder,
    /// `lost` frames missing before this one on the link (hop sequence).
    LinkGap {
        lost: u64,
    },
    /// The sending bridge started again (its hop sequence fell back).
    SenderRestart,
}

/// Counters of one subject of one topic.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct StreamCounts {
    pub received: u64,
    /// Frames lost on the Zenoh link (hop sequence gaps).
    pub link_lost: u64,
    /// Frames missing in the frame sequence (lost anywhere upstream, the link's
    /// included); 0 for event topics.
    pub sequence_lost: u64,
    /// Times the sending bridge restarted.
    pub sender_restarts: u64,
    /// Times the frame sequence fell back (a new source upstream).
    pub source_restarts: u64,
}

#[derive(Debug, Clone, Copy)]
struct Stream {
    last_hop: u64,
    last_sequence: Option<u64>,
    counts: StreamCounts,
}

/// Gap counters of one topic, by subject.
#[derive(Debug, Default)]
pub struct Gaps {
    streams: AHashMap<u32, Stream>,
}

impl Gaps {
    /// Counts an arrival of `subject` with hop sequence `hop` and frame sequence
    /// `sequence` (`None`: an event topic).
    pub fn observe(&mut self, subject: u32, hop: u64, sequence: Option<u64>) -> Arrival {
        let Some(s) = self.streams.get_mut(&subject) else {
            self.streams.insert(
                subject,
                Stream {
                    last_hop: hop,
                    last_sequence: sequence,
                    counts: StreamCounts {
                        received: 1,
                        ..Default::default()
                    },
                },
            );
            return Arrival::First;
        };
        s.counts.received += 1;
        if let (Some(last), Some(seq)) = (s.last_sequence, sequence) {
            if seq > last + 1 {
                s.counts.sequence_lost += seq - last - 1;
            } else if seq <= last {
                s.counts.source_restarts += 1;
            }
        }
        s.last_sequence = sequence.or(s.last_sequence);
        let arrival = if hop == s.last_hop + 1 {
            Arrival::InOrder
        } else if hop > s.last_hop {
            let lost = hop - s.last_hop - 1;
            s.counts.link_lost += lost;
            Arrival::LinkGap { lost }
        } else {
            s.counts.sender_restarts += 1;
            Arrival::SenderRestart
        };
        s.last_hop = hop;
        arrival
    }

    pub fn subject(&self, subject: u32) -> Option<StreamCounts> {
        self.streams.get(&subject).map(|s| s.counts)
    }

    /// Counters summed over the subjects.
    pub fn total(&self) -> StreamCounts {
        self.streams.values().fold(StreamCounts::default(), |mut t, s| {
            t.received += s.counts.received;
            t.link_lost += s.counts.link_lost;
            t.sequence_lost += s.counts.sequence_lost;
            t.sender_restarts += s.counts.sender_restarts;
            t.source_restarts += s.counts.source_restarts;
            t
        })
    }

    pub fn subjects(&self) -> usize {
        self.streams.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_link_and_sequence_gaps_per_subject() {
        let mut g = Gaps::default();
        assert_eq!(g.observe(1, 0, Some(100)), Arrival::First);
        assert_eq!(g.observe(2, 5, Some(7)), Arrival::First);
        assert_eq!(g.observe(1, 1, Some(101)), Arrival::InOrder);
        // Two frames lost on the link, and so in the sequence.
        assert_eq!(g.observe(1, 4, Some(104)), Arrival::LinkGap { lost: 2 });
        // One lost upstream of the sending bridge: the link saw all.
        assert_eq!(g.observe(1, 5, Some(106)), Arrival::InOrder);
        assert_eq!(g.observe(2, 6, Some(8)), Arrival::InOrder);
        let one = g.subject(1).unwrap();
        assert_eq!((one.received, one.link_lost, one.sequence_lost), (4, 2, 3));
        assert_eq!(g.subject(2).unwrap().link_lost, 0);
        assert_eq!(g.total().received, 6);
        assert_eq!(g.subjects(), 2);
    }

    #[test]
    fn restarts_are_not_gaps() {
        let mut g = Gaps::default();
        g.observe(1, 10, Some(500));
        assert_eq!(g.observe(1, 0, Some(501)), Arrival::SenderRestart);
        assert_eq!(g.observe(1, 1, Some(0)), Arrival::InOrder);
        let c = g.subject(1).unwrap();
        assert_eq!((c.link_lost, c.sequence_lost), (0, 0));
        assert_eq!((c.sender_restarts, c.source_restarts), (1, 1));
    }

    #[test]
    fn event_topics_count_the_hop_only() {
        let mut g = Gaps::default();
        g.observe(3, 0, None);
        assert_eq!(g.observe(3, 3, None), Arrival::LinkGap { lost: 2 });
        let c = g.subject(3).unwrap();
        assert_eq!((c.link_lost, c.sequence_lost), (2, 0));
    }
}
