//! The dashboard's picture of each subject, built from the service's topics: the latest
//! L5/S1 values, the last 30 s of them, the joint angles, the alert log and the running
//! totals. Every buffer is allocated when the subject is first seen; frames only
//! overwrite.

use ergostream_proto::{AlertEvent, CumulativeLoad, JointFrame, LoadFrame};

use crate::ipc::SOURCE_LOST_AFTER;
use crate::pipeline::monitor::{Levels, Limits, Quantity};

/// Seconds of L5/S1 history kept per subject.
pub const HISTORY_S: f64 = 30.0;
/// Frames of history kept per subject (30 s at 100 Hz).
pub const HISTORY_FRAMES: usize = 3000;
/// Alerts kept in a subject's log (oldest dropped first).
pub const ALERT_LOG: usize = 64;

/// What a subject's source is doing, judged by what arrived in the last
/// [`SOURCE_LOST_AFTER`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceState {
    /// Nothing has arrived yet.
    Waiting,
    /// IMU frames arrive but no loads yet: the service waits for the still N-pose.
    Calibrating,
    /// Loads arrive.
    Live,
    /// Frames arrived once, none for [`SOURCE_LOST_AFTER`].
    Lost,
}

/// One frame's L5/S1 values: extension, lateral flexion, twist (N m), compression (N).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    /// Estimate time, ns, the service's clock.
    pub t_ns: u64,
    pub values: [f32; 4],
}

/// A fixed-capacity ring of samples, oldest first.
#[derive(Debug, Clone)]
pub struct Ring {
    buf: Vec<Sample>,
    start: usize,
    len: usize,
    /// Samples ever pushed (a cursor for "the ones since").
    pub pushed: u64,
}

impl Ring {
    pub fn new(capacity: usize) -> Self {
        Ring {
            buf: vec![Sample::default(); capacity.max(1)],
            start: 0,
            len: 0,
            pushed: 0,
        }
    }

    pub fn push(&mut self, s: Sample) {
        let cap = self.buf.len();
        if self.len < cap {
            self.buf[(self.start + self.len) % cap] = s;
            self.len += 1;
        } else {
            self.buf[self.start] = s;
            self.start = (self.start + 1) % cap;
        }
        self.pushed += 1;
    }

    pub fn clear(&mut self) {
        self.start = 0;
        self.len = 0;
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &Sample> + '_ {
        let cap = self.buf.len();
        (0..self.len).map(move |i| &self.buf[(self.start + i) % cap])
    }

    /// The samples pushed after the cursor `since` (a past value of [`Ring::pushed`]),
    /// as far as the ring still holds them.
    pub fn since(&self, since: u64) -> impl Iterator<Item = &Sample> + '_ {
        let new = (self.pushed.saturating_sub(since) as usize).min(self.len);
        self.iter().skip(self.len - new)
    }
}

/// One row of the alert log, times in the service's clock (estimate time, ns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlertRow {
    pub quantity: u32,
    pub severity: u32,
    /// Level crossed: N m or N.
    pub level: f64,
    pub start_ns: u64,
    /// 0 while running.
    pub end_ns: u64,
    pub peak: f64,
    /// N m s or N s.
    pub impulse: f64,
    pub duration_s: f64,
}

impl AlertRow {
    pub fn running(&self) -> bool {
        self.end_ns == 0
    }
}

/// The latest loads of a subject.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Latest {
    pub sequence: u64,
    /// Estimate time, ns.
    pub t_ns: u64,
    /// IMU frame time the values were computed from, ns.
    pub frame_ns: u64,
    pub extension_nm: f64,
    pub lateral_flexion_nm: f64,
    pub twist_nm: f64,
    pub compression_n: f64,
    pub hand_load_kg: f64,
    pub flags: u32,
}

/// Everything the pages show of one subject.
#[derive(Debug, Clone)]
pub struct SubjectState {
    pub id: u32,
    pub limits: Limits,
    /// Receipt times (this host's CLOCK_MONOTONIC, ns) of the last IMU frame and the
    /// last loads; 0 never.
    pub imu_rx_ns: u64,
    pub loads_rx_ns: u64,
    /// Estimate time of the first loads of the current source, ns: the time base the
    /// pages count from.
    pub origin_ns: Option<u64>,
    pub latest: Option<Latest>,
    pub history: Ring,
    /// Joint angles of the last joint frame, rad, model variable order.
    pub q: Vec<f64>,
    pub q_sequence: u64,
    pub alerts: std::collections::VecDeque<AlertRow>,
    pub cumulative: Option<CumulativeLoad>,
    /// Frames the dashboard missed on the loads topic (sequence gaps).
    pub loads_lost: u64,
}

impl SubjectState {
    pub fn new(id: u32, limits: Limits, nv: usize) -> Self {
        SubjectState {
            id,
            limits,
            imu_rx_ns: 0,
            loads_rx_ns: 0,
            origin_ns: None,
            latest: None,
            history: Ring::new(HISTORY_FRAMES),
            q: vec![0.0; nv],
            q_sequence: 0,
            alerts: std::collections::VecDeque::with_capacity(ALERT_LOG),
            cumulative: None,
            loads_lost: 0,
        }
    }

    pub fn state(&self, now_ns: u64) -> SourceState {
        let lost = SOURCE_LOST_AFTER.as_nanos() as u64;
        let recent = |rx: u64| rx != 0 && now_ns.saturating_sub(rx) <= lost;
        if recent(self.loads_rx_ns) {
            SourceState::Live
        } else if recent(self.imu_rx_ns) {
            SourceState::Calibrating
        } else if self.imu_rx_ns == 0 && self.loads_rx_ns == 0 {
            SourceState::Waiting
        } else {
            SourceState::Lost
        }
    }

    /// An IMU frame arrived at `now_ns`.
    pub fn on_imu(&mut self, now_ns: u64) {
        self.imu_rx_ns = now_ns;
    }

    pub fn on_loads(&mut self, f: &LoadFrame, now_ns: u64) {
        if let Some(last) = &self.latest {
            if f.sequence < last.sequence || f.estimate_time_ns < last.t_ns {
                // A new source (restart from 0): a new time base and history.
                self.origin_ns = None;
                self.history.clear();
            } else if f.sequence > last.sequence + 1 {
                self.loads_lost += f.sequence - last.sequence - 1;
            }
        }
        self.origin_ns.get_or_insert(f.estimate_time_ns);
        self.loads_rx_ns = now_ns;
        let latest = Latest {
            sequence: f.sequence,
            t_ns: f.estimate_time_ns,
            frame_ns: f.timestamp_ns,
            extension_nm: f.named[0],
            lateral_flexion_nm: f.named[1],
            twist_nm: f.named[2],
            compression_n: f.l5s1_compression_n,
            hand_load_kg: f.hand_load_kg,
            flags: f.flags,
        };
        self.history.push(Sample {
            t_ns: f.estimate_time_ns,
            values: [
                latest.extension_nm as f32,
                latest.lateral_flexion_nm as f32,
                latest.twist_nm as f32,
                latest.compression_n as f32,
            ],
        });
        self.latest = Some(latest);
    }

    pub fn on_joints(&mut self, f: &JointFrame) {
        let n = self.q.len().min(f.q.len());
        self.q[..n].copy_from_slice(&f.q[..n]);
        self.q_sequence = f.sequence;
    }

    pub fn on_alert(&mut self, a: &AlertEvent) {
        if a.phase == 2 {
            if let Some(row) = self.alerts.iter_mut().rev().find(|r| {
                r.running()
                    && r.quantity == a.quantity
                    && r.severity == a.severity
                    && r.start_ns == a.start_ns
            }) {
                row.end_ns = a.end_ns.max(1);
                row.peak = a.peak;
                row.impulse = a.impulse;
                row.duration_s = a.duration_s;
                return;
            }
        }
        if self.alerts.len() == ALERT_LOG {
            self.alerts.pop_front();
        }
        self.alerts.push_back(AlertRow {
            quantity: a.quantity,
            severity: a.severity,
            level: a.level,
            start_ns: a.start_ns,
            end_ns: if a.phase == 2 { a.end_ns.max(1) } else { 0 },
            peak: a.peak,
            impulse: a.impulse,
            duration_s: a.duration_s,
        });
    }

    pub fn on_cumulative(&mut self, c: &CumulativeLoad) {
        self.cumulative = Some(*c);
    }

    /// The most severe running alert.
    pub fn running_alert(&self) -> Option<&AlertRow> {
        self.alerts
            .iter()
            .filter(|r| r.running())
            .max_by_key(|r| (r.severity, r.quantity))
    }

    /// Seconds from the time base to `t_ns` (0 before it).
    pub fn seconds(&self, t_ns: u64) -> f64 {
        match self.origin_ns {
            Some(o) if t_ns >= o => (t_ns - o) as f64 * 1e-9,
            Some(o) => -((o - t_ns) as f64 * 1e-9),
            None => 0.0,
        }
    }
}

/// 0 fine, 1 at or above the warning level, 2 at or above the critical level.
pub fn severity(levels: Levels, value: f64) -> u8 {
    if levels.critical.is_some_and(|c| value >= c) {
        2
    } else if levels.warning.is_some_and(|w| value >= w) {
        1
    } else {
        0
    }
}

/// The value the monitor judges: magnitude for lateral flexion and twist.
pub fn judged(q: Quantity, value: f64) -> f64 {
    match q {
        Quantity::LateralFlexion | Quantity::Twist => value.abs(),
        _ => value,
    }
}

/// Every subject the dashboard shows, in the order first configured or seen.
#[derive(Debug, Default)]
pub struct Hub {
    pub subjects: Vec<SubjectState>,
    index: ahash::AHashMap<u32, usize>,
}

impl Hub {
    pub fn get(&self, id: u32) -> Option<&SubjectState> {
        self.index.get(&id).map(|&i| &self.subjects[i])
    }

    pub fn get_mut(&mut self, id: u32) -> Option<&mut SubjectState> {
        self.index.get(&id).map(|&i| &mut self.subjects[i])
    }

    /// Adds a subject (no change if present); returns its state.
    pub fn add(&mut self, id: u32, limits: Limits, nv: usize) -> &mut SubjectState {
        let i = *self.index.entry(id).or_insert_with(|| {
            self.subjects.push(SubjectState::new(id, limits, nv));
            self.subjects.len() - 1
        });
        &mut self.subjects[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_keeps_the_newest_and_reports_those_since_a_cursor() {
        let mut r = Ring::new(3);
        for t in 0..5 {
            r.push(Sample {
                t_ns: t,
                values: [0.0; 4],
            });
        }
        assert_eq!(r.iter().map(|s| s.t_ns).collect::<Vec<_>>(), [2, 3, 4]);
        assert_eq!(r.since(3).map(|s| s.t_ns).collect::<Vec<_>>(), [3, 4]);
        assert_eq!(r.since(0).count(), 3);
        assert_eq!(r.since(5).count(), 0);
    }

    #[test]
    fn an_alert_end_closes_its_start() {
        let mut s = SubjectState::new(1, Limits::default(), 38);
        let mut a = AlertEvent {
            sequence: 10,
            start_ns: 1_000,
            end_ns: 0,
            subject_id: 1,
            phase: 1,
            quantity: 3,
            severity: 1,
            level: 3400.0,
            peak: 3500.0,
            impulse: 0.0,
            duration_s: 0.0,
        };
        s.on_alert(&a);
        assert!(s.running_alert().is_some());
        a.phase = 2;
        a.end_ns = 2_000;
        a.duration_s = 1e-6;
        s.on_alert(&a);
        assert_eq!(s.alerts.len(), 1);
        assert!(s.running_alert().is_none());
        assert_eq!(s.alerts[0].end_ns, 2_000);
    }

    #[test]
    fn severity_follows_the_levels() {
        let l = Levels {
            warning: Some(10.0),
            critical: Some(20.0),
        };
        assert_eq!(severity(l, 5.0), 0);
        assert_eq!(severity(l, 10.0), 1);
        assert_eq!(severity(l, 25.0), 2);
        assert_eq!(severity(Levels::default(), 1e9), 0);
    }
}
