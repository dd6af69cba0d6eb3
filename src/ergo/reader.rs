//! A whole session file in memory: the reader of `replay` and `export` (`inspect`
//! and `analyze` go through the records one by one with [`super::format::SessionReader`]).
//!
//! Records are kept by kind, each list in file order, with the file's order of kinds
//! beside them so a replay can publish them as they were recorded. A damaged tail is
//! part of the value ([`Session::damage`]): the records before it are kept.

use std::path::Path;

use ergostream_proto::{AlertEvent, HandLoad, ImuFrame, TruthFrame};

use super::format::{open, Annotation, Header, Record, SessionError, StatedNPose};

/// A session's header and records.
#[derive(Debug)]
pub struct Session {
    /// The file's name as errors and reports give it.
    pub file: String,
    pub header: Header,
    pub frames: Vec<ImuFrame>,
    pub truth: Vec<TruthFrame>,
    pub hand_loads: Vec<HandLoad>,
    pub annotations: Vec<Annotation>,
    pub alerts: Vec<AlertEvent>,
    /// The N-pose the recording's own system calibrated with, if it states one.
    pub stated_n_pose: Option<StatedNPose>,
    /// Why reading stopped before the end of the file (a cut or corrupt record).
    pub damage: Option<SessionError>,
    order: Vec<Kind>,
}

/// Which list a record went to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Imu,
    Truth,
    HandLoad,
    Annotation,
    Alert,
}

/// One record of a [`Session`], borrowed.
#[derive(Debug, Clone, Copy)]
pub enum RecordRef<'a> {
    Imu(&'a ImuFrame),
    Truth(&'a TruthFrame),
    HandLoad(&'a HandLoad),
    Annotation(&'a Annotation),
    Alert(&'a AlertEvent),
}

/// Reads every record of the session file at `path`; only a file that cannot be
/// opened or whose header is unusable is an error.
pub fn read(path: &Path) -> Result<Session, SessionError> {
    let mut reader = open(path)?;
    let mut s = Session {
        file: path.display().to_string(),
        header: reader.header.clone(),
        frames: Vec::new(),
        truth: Vec::new(),
        hand_loads: Vec::new(),
        annotations: Vec::new(),
        alerts: Vec::new(),
        stated_n_pose: None,
        damage: None,
        order: Vec::new(),
    };
    while let Some(r) = reader.next_record() {
        let kind = match r {
            Ok(Record::Imu(f)) => {
                s.frames.push(*f);
                Kind::Imu
            }
            Ok(Record::Truth(t)) => {
                s.truth.push(*t);
                Kind::Truth
            }
            Ok(Record::HandLoad(h)) => {
                s.hand_loads.push(h);
                Kind::HandLoad
            }
            Ok(Record::Annotation(a)) => {
                s.annotations.push(a);
                Kind::Annotation
            }
            Ok(Record::Alert(a)) => {
                s.alerts.push(a);
                Kind::Alert
            }
            Ok(Record::NPose(n)) => {
                s.stated_n_pose = Some(n);
                continue;
            }
            Err(e) => {
                s.damage = Some(e);
                break;
            }
        };
        s.order.push(kind);
    }
    Ok(s)
}

impl Session {
    /// Records read (the valid ones, before any damage).
    pub fn records(&self) -> usize {
        self.order.len()
    }

    /// The records in file order.
    pub fn in_file_order(&self) -> impl Iterator<Item = RecordRef<'_>> + '_ {
        let (mut imu, mut truth, mut load, mut note, mut alert) = (0, 0, 0, 0, 0);
        let next = |i: &mut usize| {
            *i += 1;
            *i - 1
        };
        self.order.iter().map(move |k| match k {
            Kind::Imu => RecordRef::Imu(&self.frames[next(&mut imu)]),
            Kind::Truth => RecordRef::Truth(&self.truth[next(&mut truth)]),
            Kind::HandLoad => RecordRef::HandLoad(&self.hand_loads[next(&mut load)]),
            Kind::Annotation => RecordRef::Annotation(&self.annotations[next(&mut note)]),
            Kind::Alert => RecordRef::Alert(&self.alerts[next(&mut alert)]),
        })
    }

    /// Every hand-load change as recorded: (sensor time ns, kg).
    pub fn load_changes(&self) -> Vec<(u64, f64)> {
        self.hand_loads.iter().map(|h| (h.timestamp_ns, h.kg)).collect()
    }
}

/// A hand-load change that is a mass (finite, not negative): (sensor time ns, kg); the
/// others are logged and left out.
pub fn mass_change(h: &HandLoad) -> Option<(u64, f64)> {
    match ergostream_proto::plausible::check_hand_load(h.kg) {
        Ok(()) => Some((h.timestamp_ns, h.kg)),
        Err(e) => {
            tracing::warn!("hand load record ignored: {e}");
            None
        }
    }
}
