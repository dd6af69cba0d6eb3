//! What a session holds beyond its records: its time span, sequence gaps and sensor
//! dropouts.

use ergostream_proto::N_SENSORS;

use super::reader::Session;

/// A session's frames, counted.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Summary {
    /// Sensor time of the first and the last IMU frame, ns.
    pub first_ns: Option<u64>,
    pub last_ns: u64,
    /// Sequence gaps: (after sequence, frames missing).
    pub gaps: Vec<(u64, u64)>,
    /// Missing samples per sensor.
    pub dropouts: [u64; N_SENSORS],
}

pub fn summarize(session: &Session) -> Summary {
    let mut s = Summary::default();
    let mut last_seq: Option<u64> = None;
    for f in &session.frames {
        s.first_ns.get_or_insert(f.timestamp_ns);
        s.last_ns = f.timestamp_ns;
        if let Some(l) = last_seq {
            if f.sequence > l.saturating_add(1) {
                s.gaps.push((l, f.sequence - l - 1));
            }
        }
        last_seq = Some(f.sequence);
        for (i, d) in s.dropouts.iter_mut().enumerate() {
            if f.valid_mask & (1 << i) == 0 {
                *d += 1;
            }
        }
    }
    s
}
