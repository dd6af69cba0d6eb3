//! What a session holds beyond its records: its time span, sequence gaps, sensor
//! dropouts (and the sensors of its layout that never report) and the frames the checks
//! of live ingest reject ([`FrameScreen`]), read record by record in bounded memory.

use std::io::Read;

use ergostream_proto::{AlertEvent, HandLoad, SensorSite, N_SENSORS};

use super::format::{Annotation, Record, SessionError, SessionReader, StatedNPose};
use crate::model::layout::SensorLayout;
use crate::pipeline::recording_run::{starts_stream, FrameScreen};

/// Hand-load changes and alert events a summary lists at most.
pub const LISTED: usize = 20;
/// Sequence gaps a summary lists at most.
pub const GAPS_LISTED: usize = 10;
/// Annotations a summary lists at most.
pub const ANNOTATIONS_LISTED: usize = 100;

/// A session's records, counted.
#[derive(Debug, Default, Clone)]
pub struct Summary {
    /// IMU frames and truth frames.
    pub frames: u64,
    pub truth: u64,
    /// Sensor time of the first and the last IMU frame, ns.
    pub first_ns: Option<u64>,
    pub last_ns: u64,
    /// Sequence gaps between the frames the checks accept (as live ingest counts lost
    /// frames): how many, the frames missing, and the first [`GAPS_LISTED`] (after
    /// sequence, frames missing).
    pub gaps: u64,
    pub lost: u64,
    pub first_gaps: Vec<(u64, u64)>,
    /// Missing samples per sensor.
    pub dropouts: [u64; N_SENSORS],
    /// The frame checks of live ingest over every IMU frame.
    pub screen: FrameScreen,
    /// Hand-load changes and alert events, and the first [`LISTED`] of each.
    pub hand_loads: u64,
    pub first_hand_loads: Vec<HandLoad>,
    pub alerts: u64,
    pub first_alerts: Vec<AlertEvent>,
    /// Annotations, and the first [`ANNOTATIONS_LISTED`].
    pub annotations: u64,
    pub first_annotations: Vec<Annotation>,
    /// The N-pose the recording's own system calibrated with, if stated.
    pub stated_n_pose: Option<StatedNPose>,
    /// Sequence of the last frame the checks accepted in the current stream.
    last_accepted: Option<u64>,
}

impl Summary {
    /// Counts the session's next record.
    pub fn record(&mut self, record: &Record) {
        match record {
            Record::Imu(f) => {
                self.frames += 1;
                self.first_ns.get_or_insert(f.timestamp_ns);
                self.last_ns = f.timestamp_ns;
                for (i, d) in self.dropouts.iter_mut().enumerate() {
                    if f.valid_mask & (1 << i) == 0 {
                        *d += 1;
                    }
                }
                if starts_stream(f) {
                    self.last_accepted = None;
                }
                let lost = self.screen.ingest().lost;
                if self.screen.check(f).is_ok() {
                    let missing = self.screen.ingest().lost - lost;
                    if let (Some(after), true) = (self.last_accepted, missing > 0) {
                        self.gaps += 1;
                        self.lost += missing;
                        if self.first_gaps.len() < GAPS_LISTED {
                            self.first_gaps.push((after, missing));
                        }
                    }
                    self.last_accepted = Some(f.sequence);
                }
            }
            Record::Truth(_) => self.truth += 1,
            Record::HandLoad(h) => {
                self.hand_loads += 1;
                if self.first_hand_loads.len() < LISTED {
                    self.first_hand_loads.push(*h);
                }
            }
            Record::Alert(a) => {
                self.alerts += 1;
                if self.first_alerts.len() < LISTED {
                    self.first_alerts.push(*a);
                }
            }
            Record::Annotation(a) => {
                self.annotations += 1;
                if self.first_annotations.len() < ANNOTATIONS_LISTED {
                    self.first_annotations.push(a.clone());
                }
            }
            Record::NPose(n) => self.stated_n_pose = Some(n.clone()),
        }
    }

    /// The sensors of `layout` without a sample in any IMU frame (none without frames).
    pub fn silent(&self, layout: SensorLayout) -> Vec<SensorSite> {
        layout
            .sites()
            .filter(|s| self.frames > 0 && self.dropouts[*s as usize] == self.frames)
            .collect()
    }
}

/// Reads the rest of the session: its summary, and why reading stopped before the
/// end of the file (a cut or corrupt record; the records before it are counted).
pub fn summarize<R: Read>(reader: &mut SessionReader<R>) -> (Summary, Option<SessionError>) {
    let mut s = Summary::default();
    while let Some(r) = reader.next_record() {
        match r {
            Ok(r) => s.record(&r),
            Err(e) => return (s, Some(e)),
        }
    }
    (s, None)
}
