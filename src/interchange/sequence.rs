//! Table rows to numbered frames: sensor times and sequence numbers from a time
//! column.

use ergostream_proto::ImuFrame;

use super::rate::clock_rate;

/// Longest session a table may hold, s.
const MAX_DURATION_S: f64 = 1e6;

/// Why a row's time is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RowTimeError {
    #[error("`{}` is not a finite time", crate::support::text::Shown(*.0))]
    NotFinite(f64),
    #[error("{} does not follow {}", crate::support::text::Shown(*t), crate::support::text::Shown(*last))]
    NotIncreasing { t: f64, last: f64 },
    #[error("{since_s:.0} s after the first row is beyond a session's length")]
    TooLate { since_s: f64 },
}

/// Collects frames from table rows, then numbers them at the table's rate: times
/// (relative to the first row) to sensor times and sequence numbers, and the checks
/// every format shares.
pub(crate) struct FrameSink {
    subject: u32,
    rows: Vec<(f64, ImuFrame)>,
}

impl FrameSink {
    pub fn new(subject: u32) -> Self {
        FrameSink {
            subject,
            rows: Vec::new(),
        }
    }

    /// An empty frame for table time `t` (s): sensor time 1 s + `t` - the first row's
    /// time. Rows must come in increasing time.
    pub fn frame_at(&self, t: f64) -> Result<ImuFrame, RowTimeError> {
        if !t.is_finite() {
            return Err(RowTimeError::NotFinite(t));
        }
        if let Some(&(last, _)) = self.rows.last() {
            if t <= last {
                return Err(RowTimeError::NotIncreasing { t, last });
            }
        }
        let since_s = t - self.rows.first().map_or(t, |r| r.0);
        if since_s > MAX_DURATION_S {
            return Err(RowTimeError::TooLate { since_s });
        }
        Ok(ImuFrame {
            timestamp_ns: 1_000_000_000 + (since_s * 1e9).round() as u64,
            subject_id: self.subject,
            ..Default::default()
        })
    }

    pub fn push(&mut self, t: f64, f: ImuFrame) {
        self.rows.push((t, f));
    }

    /// The rows' table times, s.
    pub fn times(&self) -> Vec<f64> {
        self.rows.iter().map(|r| r.0).collect()
    }

    /// The frames numbered: sequence = time since the first row x the time column's
    /// clock rate ([`clock_rate`], else `rate_hz`), rounded, and at least one more than
    /// the previous frame's, so missing rows become gaps while clock jitter neither
    /// drops rows nor invents gaps. A row less than a quarter period after the previous
    /// one is dropped as a duplicate (counted).
    pub fn finish(self, rate_hz: f64) -> (Vec<ImuFrame>, usize) {
        let times = self.times();
        let rate = clock_rate(&times).unwrap_or(rate_hz);
        let first = times.first().copied().unwrap_or(0.0);
        let mut frames: Vec<ImuFrame> = Vec::with_capacity(self.rows.len());
        let mut dropped = 0;
        let mut last: Option<f64> = None;
        for (t, mut f) in self.rows {
            if last.is_some_and(|l| (t - l) * rate < 0.25) {
                dropped += 1;
                continue;
            }
            let at = ((t - first) * rate).round() as u64;
            f.sequence = frames.last().map_or(at, |p| at.max(p.sequence + 1));
            last = Some(t);
            frames.push(f);
        }
        (frames, dropped)
    }
}
