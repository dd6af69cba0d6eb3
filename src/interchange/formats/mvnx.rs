//! Xsens MVNX (the XML export of MVN Analyze/Animate) read as IMU frames, streamed.
//!
//! Written from the MVN User Manual's appendix on the MVNX file format: a root `mvnx`
//! (attribute `version`) holds `subject` (attributes `label`, `frameRate` in Hz,
//! `segmentCount`, ...), which holds `segments`, `sensors` (one `<sensor label="..."/>`
//! per sensor, in the order the frame data lists them), `joints`, ..., then `frames`
//! (attributes `segmentCount`, `sensorCount`, ...). Each `frame` has `time` (ms since
//! the start), `index` (the frame number), `tc`, `ms` and `type`: the calibration
//! frames (`identity`, `tpose`, `tpose-isb`, ...) carry no motion and are skipped;
//! `normal` frames (or frames without `type`) are read. Of a frame's children two are
//! read, the others skipped unparsed:
//! - `sensorOrientation`: 4 numbers per sensor, `q0 q1 q2 q3` (scalar first), the
//!   rotation from sensor to MVN's global frame (z up, as ours);
//! - `sensorFreeAcceleration` (optional): 3 numbers per sensor, m/s², global frame,
//!   gravity removed.
//!
//! Numbers are separated by white space. Sensor labels are mapped to our sites with
//! [`mvn::site_of`]: `T8` (sternum) is our `chest`; MVN has no T3 sensor, and T3 and
//! chest measure the same trunk segment, so no joint is assumed without it; the two
//! shoulder sensors (`RightShoulder`, `LeftShoulder`, on the scapulae) are read and
//! checked like the others and left out (noticed once). A label MVN does not use is
//! refused.
//!
//! A frame's `sequence` is its `index` minus the first normal frame's (gaps are missing
//! frames), its `timestamp_ns` 1 s + `time`. The rate is `--rate` if given, else the
//! subject's `frameRate`, else the rate the `time` attributes show; a given or stated
//! rate more than 5 % from the times of the first [`PREFETCH`] frames is refused
//! ([`choose_rate`]). MVNX sensor data has no angular rates: every sample is marked
//! [`status::GYRO_DERIVED`]. A quaternion of four NaN is a missing sample (counted);
//! partly NaN, not unit, a wrong count of values or a non-number is an error.
//!
//! The file is never held whole: events are pulled one at a time from a buffered
//! reader; one event (a tag or a run of text) may hold at most [`MAX_EVENT_BYTES`],
//! the text of one value element [`MAX_VALUES_BYTES`], elements nest at most
//! [`MAX_DEPTH`] deep with names of at most [`MAX_NAME_BYTES`], so the memory a file
//! takes is bounded whatever its bytes. Errors name the file, the byte offset and line
//! of the event, the frame index and the element or attribute.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use ergostream_proto::{status, ImuFrame, SensorSite};
use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

use crate::interchange::orientation::set_orientation;
use crate::interchange::rate::{choose_rate, RateError};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::dynamics::STANDARD_GRAVITY;
use crate::ergo::format::StatedNPose;
use crate::interchange::{FrameStream, ImportError, StreamFacts, World, MAX_FREE_ACC_M_S2, MAX_RATE_RAD_S};
use crate::model::mvn;
use crate::support::files::{excerpt, ReadError};

/// Longest event (one tag with its attributes, or one run of text), bytes (1 MiB; a
/// frame's longest element is a few KB).
pub const MAX_EVENT_BYTES: u64 = 1 << 20;
/// Longest text of one value element, bytes (64 KiB; 17 quaternions are about 1 KB).
pub const MAX_VALUES_BYTES: usize = 1 << 16;
/// Deepest nesting of elements (MVNX nests 6 deep).
pub const MAX_DEPTH: usize = 32;
/// Longest element name, bytes.
pub const MAX_NAME_BYTES: usize = 256;
/// Most sensors a subject may list (MVN has 17).
pub const MAX_SENSORS: usize = 64;
/// Frames read ahead to check the rate against their `time`.
pub const PREFETCH: usize = 256;
/// Largest angle a sensor's mounting in its segment (segment and sensor orientations of
/// one frame) may lie from the trial's, rad: MVN applies one calibration to a trial, so
/// beyond it the file's segment and sensor data contradict each other.
pub const MAX_MOUNT_SPREAD_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;
/// Largest tilt from upright of a sensor's segment in the `npose` calibration frame,
/// rad: MVN's segment frames are upright in the N-pose.
pub const MAX_NPOSE_TILT_RAD: f64 = 30.0 * std::f64::consts::PI / 180.0;
/// Latest `time` a frame may have, ms (1e6 s, the longest session).
const MAX_TIME_MS: f64 = 1e9;

/// A problem in an MVNX file, where it is: byte offset and line of the event, the
/// frame's `index` when inside one, and the element or attribute.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: byte {offset} (line {line}): {}{field}: {message}", frame.map_or(String::new(), |i| format!("frame index {i}: ")))]
pub struct MvnxError {
    pub file: String,
    pub offset: u64,
    pub line: u64,
    pub frame: Option<i64>,
    pub field: String,
    pub message: String,
}

/// The input as quick-xml reads it, counting the bytes and lines it has consumed and
/// failing once one event has taken more than [`MAX_EVENT_BYTES`] (so quick-xml's
/// buffer cannot grow without bound).
struct Counted<R> {
    inner: BufReader<R>,
    offset: u64,
    line: u64,
    /// Bytes consumed since the current event began.
    event: u64,
    overrun: bool,
}

impl<R: Read> Read for Counted<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = {
            let available = self.fill_buf()?;
            let n = available.len().min(buf.len());
            buf[..n].copy_from_slice(&available[..n]);
            n
        };
        self.consume(n);
        Ok(n)
    }
}

impl<R: Read> BufRead for Counted<R> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        if self.event > MAX_EVENT_BYTES {
            self.overrun = true;
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                "one event longer than the limit",
            ));
        }
        self.inner.fill_buf()
    }

    fn consume(&mut self, n: usize) {
        let consumed = &self.inner.buffer()[..n];
        self.line += consumed.iter().filter(|&&b| b == b'\n').count() as u64;
        self.offset += n as u64;
        self.event += n as u64;
        self.inner.consume(n);
    }
}

/// The elements the reader follows; everything else is `Other`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Element {
    Mvnx,
    Subject,
    Sensors,
    Sensor,
    Frames,
    Frame,
    Orientation,
    FreeAcc,
    /// `sensorAngularVelocity`.
    Gyro,
    /// `sensorAcceleration`.
    Acc,
    Segments,
    Segment,
    /// A frame's `orientation`: the segments'.
    SegmentOrientation,
    Other,
}

/// Where an event began: byte offset and line.
#[derive(Debug, Clone, Copy, Default)]
struct At {
    offset: u64,
    line: u64,
}

/// One sensor of the file, in frame-data order.
#[derive(Debug, Clone)]
struct Slot {
    label: String,
    site: Option<SensorSite>,
}

/// The normal frame being read.
#[derive(Debug)]
struct Current {
    index: i64,
    time_ms: f64,
    frame: ImuFrame,
    orientation: bool,
    /// Free acceleration per sensor slot (NaN where not given).
    free_acc: Option<Vec<[f64; 3]>>,
    /// Angular rate (rad/s, sensor frame) and acceleration (m/s², sensor frame,
    /// gravity included) per sensor slot.
    gyro: Option<Vec<[f64; 3]>>,
    acc: Option<Vec<[f64; 3]>>,
    /// Segment orientations (segment → global, w x y z), in `segments` order.
    segments: Option<Vec<[f64; 4]>>,
    /// Sensor orientations per slot (NaN: missing).
    sensors: Vec<[f64; 4]>,
}

/// An MVNX file read frame by frame ([`FrameStream`]).
pub struct MvnxReader<R: Read> {
    xml: Reader<Counted<R>>,
    file: String,
    subject: u32,
    facts: StreamFacts,
    slots: Vec<Slot>,
    stack: Vec<Element>,
    buf: Vec<u8>,
    /// Text of the value element being read, and where it began.
    text: String,
    text_at: At,
    /// Where the current event began.
    at: At,
    root_seen: bool,
    subject_seen: bool,
    sensors_seen: bool,
    frames_seen: bool,
    frame_rate: Option<(f64, At)>,
    /// Inside a skipped (calibration) frame.
    skipping: bool,
    current: Option<Current>,
    pending: VecDeque<ImuFrame>,
    first_index: Option<i64>,
    last: Option<(i64, f64)>,
    skipped_types: Vec<String>,
    skipped_frames: usize,
    missing_samples: usize,
    frames_without_free_acc: usize,
    /// The frame the last [`Step::Frame`] completed, and its `time` (ms).
    ready: Option<(ImuFrame, f64)>,
    /// Normal frames completed so far.
    frames_read: usize,
    /// Where and how the file ended early, once it did after complete frames.
    cut: Option<String>,
    /// Labels MVN does not use (props), ignored.
    unknown_labels: Vec<String>,
    /// The `segments` labels, in frame-data order.
    segment_labels: Vec<String>,
    /// The calibration frame being read (its kind), and the `npose` frame's segment
    /// orientations.
    calibration_kind: Option<String>,
    npose: Option<(Vec<[f64; 4]>, At)>,
    /// Each slot's mounting in its segment (segment → sensor as MVN applies it,
    /// summed quaternions over the first frames, then fixed), and the largest angle
    /// a frame's mounting was seen from it (rad), with that frame's index.
    mounts: Vec<Option<nalgebra::Vector4<f64>>>,
    mount_frames: usize,
    mount_spread: Option<(f64, i64)>,
    /// Frames with the sensors' own angular rates, and with free accelerations derived
    /// from `sensorAcceleration`.
    frames_with_gyro: usize,
    frames_with_acc: usize,
    done: bool,
}

/// Opens the MVNX file `path` (named `file` in errors) for a stream of `subject`'s
/// frames; `rate_hz` overrules the file's rate.
pub fn open(
    path: &Path,
    file: &str,
    subject: u32,
    rate_hz: Option<f64>,
) -> Result<MvnxReader<std::fs::File>, ImportError> {
    let f = std::fs::File::open(path).map_err(|source| ReadError::Io {
        file: file.into(),
        source,
    })?;
    MvnxReader::new(f, file, subject, rate_hz)
}

impl<R: Read> MvnxReader<R> {
    /// Reads the head of `input` (up to the first [`PREFETCH`] frames) for the facts.
    pub fn new(input: R, file: &str, subject: u32, rate_hz: Option<f64>) -> Result<Self, ImportError> {
        let counted = Counted {
            inner: BufReader::with_capacity(1 << 16, input),
            offset: 0,
            line: 1,
            event: 0,
            overrun: false,
        };
        let mut r = MvnxReader {
            xml: Reader::from_reader(counted),
            file: file.into(),
            subject,
            facts: StreamFacts {
                rate_hz: 0.0,
                declared: 0,
            },
            slots: Vec::new(),
            stack: Vec::new(),
            buf: Vec::new(),
            text: String::new(),
            text_at: At::default(),
            at: At::default(),
            root_seen: false,
            subject_seen: false,
            sensors_seen: false,
            frames_seen: false,
            frame_rate: None,
            skipping: false,
            current: None,
            pending: VecDeque::new(),
            first_index: None,
            last: None,
            skipped_types: Vec::new(),
            skipped_frames: 0,
            missing_samples: 0,
            frames_without_free_acc: 0,
            ready: None,
            frames_read: 0,
            cut: None,
            unknown_labels: Vec::new(),
            segment_labels: Vec::new(),
            calibration_kind: None,
            npose: None,
            mounts: Vec::new(),
            mount_frames: 0,
            mount_spread: None,
            frames_with_gyro: 0,
            frames_with_acc: 0,
            done: false,
        };
        let mut times = Vec::new();
        while r.pending.len() < PREFETCH {
            match r.step()? {
                Step::Frame => {
                    let (f, time_ms) = r.ready.take().expect("a frame step leaves its frame");
                    times.push(time_ms * 1e-3);
                    r.pending.push_back(f);
                }
                Step::More => {}
                Step::End => break,
            }
        }
        if !r.frames_seen {
            return Err(r
                .err_here(
                    None,
                    "mvnx/subject/frames",
                    "no `frames` element: not an MVNX recording".into(),
                )
                .into());
        }
        if r.pending.is_empty() && r.done {
            let which = if r.skipped_frames > 0 {
                format!("only the {} calibration frames", r.skipped_frames)
            } else {
                "no frames".into()
            };
            return Err(r
                .err_here(None, "frames", format!("{which}: no `normal` frame to import"))
                .into());
        }
        let stated = r.frame_rate.map(|(rate, _)| rate);
        let rate_hz = choose_rate(rate_hz, stated, &times).map_err(|e| {
            let at = r.frame_rate.map_or(r.at, |(_, at)| at);
            let message = match e {
                RateError::TooFewRows => {
                    "absent, and too few frames to tell the rate from their `time`: give --rate".into()
                }
                RateError::Disagrees {
                    from,
                    rate_hz,
                    shown_hz,
                } => format!("{from} {rate_hz} Hz disagrees with the {shown_hz} Hz the frames' `time` shows"),
                e => e.to_string(),
            };
            r.err_at(at, None, "subject frameRate", message)
        })?;
        r.facts = StreamFacts {
            rate_hz,
            declared: r
                .slots
                .iter()
                .filter_map(|s| s.site)
                .fold(0, |m, s| m | (1 << s as usize)),
        };
        Ok(r)
    }

    fn err_at(&self, at: At, frame: Option<i64>, field: &str, message: String) -> MvnxError {
        MvnxError {
            file: self.file.clone(),
            offset: at.offset,
            line: at.line,
            frame,
            field: excerpt(field).into_owned(),
            message,
        }
    }

    /// An error at the current event, inside the current frame if any.
    fn err_here(&self, frame: Option<i64>, field: &str, message: String) -> MvnxError {
        self.err_at(
            self.at,
            frame.or(self.current.as_ref().map(|c| c.index)),
            field,
            message,
        )
    }

    /// A quick-xml error (or the input's) as an import error.
    fn xml_error(&self, e: quick_xml::Error) -> ImportError {
        let counted = self.xml.get_ref();
        if counted.overrun {
            let message =
                format!("more than {MAX_EVENT_BYTES} bytes in one tag or run of text: not MVNX, or damaged");
            let field = match self.parent() {
                Some(Element::Orientation | Element::FreeAcc) => self.value_name(),
                _ => "XML",
            };
            return self.err_here(None, field, message).into();
        }
        if let quick_xml::Error::Io(io) = &e {
            return ImportError::Input(ReadError::Io {
                file: self.file.clone(),
                source: std::io::Error::new(io.kind(), io.to_string()),
            });
        }
        let at = At {
            offset: self.xml.error_position().max(self.at.offset),
            line: self.at.line,
        };
        let message = crate::support::files::shortened(&e.to_string(), crate::support::files::MESSAGE_CHARS)
            .into_owned();
        self.err_at(at, None, "XML", format!("{message}: not well-formed XML"))
            .into()
    }

    /// Reads one event and acts on it.
    fn step(&mut self) -> Result<Step, ImportError> {
        if self.done {
            return Ok(Step::End);
        }
        let result = self.step_inner();
        if result.is_err() {
            self.done = true;
        }
        result
    }

    fn step_inner(&mut self) -> Result<Step, ImportError> {
        self.buf.clear();
        {
            let c = self.xml.get_mut();
            c.event = 0;
            self.at = At {
                offset: c.offset,
                line: c.line,
            };
        }
        let mut buf = std::mem::take(&mut self.buf);
        let event = self.xml.read_event_into(&mut buf);
        let step = match event {
            // Every syntax error quick-xml reports is the input ending inside markup.
            Err(quick_xml::Error::Syntax(e)) if !self.xml.get_ref().overrun => {
                self.cut_short(&format!("the file ends inside a tag ({e})"))
            }
            Err(e) => Err(self.xml_error(e)),
            Ok(Event::Start(e)) => self.start(&e, false),
            Ok(Event::Empty(e)) => self.start(&e, true),
            Ok(Event::End(_)) => self.end(),
            Ok(Event::Text(t)) => {
                let t = t.into_inner();
                self.text(&t, "text")
            }
            Ok(Event::CData(t)) => {
                let t = t.into_inner();
                self.text(&t, "CDATA")
            }
            Ok(Event::GeneralRef(_)) => self.reference(),
            Ok(Event::Eof) => self.eof(),
            Ok(Event::Comment(_) | Event::Decl(_) | Event::PI(_) | Event::DocType(_)) => Ok(Step::More),
        };
        self.buf = buf;
        step
    }

    fn parent(&self) -> Option<Element> {
        self.stack.last().copied()
    }

    fn start(&mut self, e: &BytesStart<'_>, empty: bool) -> Result<Step, ImportError> {
        let name = e.local_name();
        let name = name.as_ref();
        if name.len() > MAX_NAME_BYTES {
            let message = format!("an element name longer than {MAX_NAME_BYTES} bytes: not MVNX");
            return Err(self.err_here(None, "XML", message).into());
        }
        let name = name.to_string();
        if self.stack.len() >= MAX_DEPTH {
            let message = format!("elements nested deeper than {MAX_DEPTH}: not MVNX");
            return Err(self.err_here(None, &name, message).into());
        }
        let element = match (self.parent(), &*name) {
            (None, _) if self.root_seen => {
                return Err(self
                    .err_here(None, &name, "a second root element after `mvnx`".into())
                    .into())
            }
            (None, "mvnx") => Element::Mvnx,
            (None, other) => {
                let message = format!(
                    "the root element is `{}`, not `mvnx`: not an MVNX file",
                    excerpt(other)
                );
                return Err(self.err_here(None, other, message).into());
            }
            (Some(Element::Mvnx), "subject") if !self.subject_seen => Element::Subject,
            (Some(Element::Mvnx), "frames") => {
                let message = "outside `subject`: MVNX keeps the frames in `mvnx/subject/frames`".into();
                return Err(self.err_here(None, "frames", message).into());
            }
            (Some(Element::Subject), "sensors") if !self.sensors_seen => Element::Sensors,
            (Some(Element::Sensors), "sensor") => Element::Sensor,
            (Some(Element::Subject), "frames") if !self.frames_seen => Element::Frames,
            (Some(Element::Frames), "frame") => Element::Frame,
            (Some(Element::Frame), "sensorOrientation") if !self.skipping => Element::Orientation,
            (Some(Element::Frame), "sensorFreeAcceleration") if !self.skipping => Element::FreeAcc,
            (Some(Element::Frame), "sensorAngularVelocity") if !self.skipping => Element::Gyro,
            (Some(Element::Frame), "sensorAcceleration") if !self.skipping => Element::Acc,
            (Some(Element::Frame), "orientation")
                if !self.skipping || self.calibration_kind.as_deref() == Some("npose") =>
            {
                Element::SegmentOrientation
            }
            (Some(Element::Subject), "segments") if self.segment_labels.is_empty() => Element::Segments,
            (Some(Element::Segments), "segment") => Element::Segment,
            _ => Element::Other,
        };
        match element {
            Element::Mvnx => self.root_seen = true,
            Element::Subject => {
                self.subject_seen = true;
                if let Some(v) = self.attribute(e, "subject", "frameRate")? {
                    let rate = v.trim().parse::<f64>().ok().filter(|r| r.is_finite() && *r > 0.0);
                    let rate = rate.ok_or_else(|| {
                        self.err_here(
                            None,
                            "subject frameRate",
                            format!("`{}` is not a positive rate", excerpt(&v)),
                        )
                    })?;
                    self.frame_rate = Some((rate, self.at));
                }
            }
            Element::Sensors => self.sensors_seen = true,
            Element::Segments => {}
            Element::Sensor => self.sensor(e)?,
            Element::Frames => self.frames(e)?,
            Element::Frame => self.frame(e)?,
            Element::Segment => {
                let label = self.attribute(e, "segment", "label")?.unwrap_or_default();
                if self.segment_labels.len() >= MAX_SENSORS {
                    let message = format!("more than {MAX_SENSORS} segments listed (MVN has 23)");
                    return Err(self.err_here(None, "segments", message).into());
                }
                self.segment_labels.push(excerpt(&label).into_owned());
            }
            Element::Orientation
            | Element::FreeAcc
            | Element::Gyro
            | Element::Acc
            | Element::SegmentOrientation => {
                let given = match (element, &self.current) {
                    (Element::SegmentOrientation, None) => self.npose.is_some(),
                    (_, None) => false,
                    (Element::Orientation, Some(c)) => c.orientation,
                    (Element::FreeAcc, Some(c)) => c.free_acc.is_some(),
                    (Element::Gyro, Some(c)) => c.gyro.is_some(),
                    (Element::Acc, Some(c)) => c.acc.is_some(),
                    (_, Some(c)) => c.segments.is_some(),
                };
                let name = name_of(element);
                if given {
                    return Err(self
                        .err_here(None, name, "given twice in one frame".into())
                        .into());
                }
                self.text.clear();
                self.text_at = At {
                    offset: self.xml.get_ref().offset,
                    line: self.xml.get_ref().line,
                };
            }
            Element::Other => {}
        }
        if empty {
            self.stack.push(element);
            return self.end();
        }
        self.stack.push(element);
        Ok(Step::More)
    }

    /// Attribute `key` of `e` (raw text), the element named `element` in errors.
    fn attribute(&self, e: &BytesStart<'_>, element: &str, key: &str) -> Result<Option<String>, ImportError> {
        for a in e.attributes() {
            let a = a.map_err(|err| self.err_here(None, element, format!("{err}: not well-formed XML")))?;
            if a.key.local_name().as_ref() == key {
                return Ok(Some(a.value.into_owned()));
            }
        }
        Ok(None)
    }

    fn sensor(&mut self, e: &BytesStart<'_>) -> Result<(), ImportError> {
        let Some(label) = self.attribute(e, "sensor", "label")? else {
            return Err(self.err_here(None, "sensor label", "missing".into()).into());
        };
        if self.slots.len() >= MAX_SENSORS {
            let message = format!("more than {MAX_SENSORS} sensors listed (MVN has 17)");
            return Err(self.err_here(None, "sensors", message).into());
        }
        if !mvn::SENSORS.contains(&label.as_str()) && !self.unknown_labels.contains(&label) {
            self.unknown_labels.push(excerpt(&label).into_owned());
        }
        if self.slots.iter().any(|s| s.label == label) {
            let message = format!("`{label}` is listed twice");
            return Err(self.err_here(None, "sensor label", message).into());
        }
        self.slots.push(Slot {
            site: mvn::site_of(&label),
            label,
        });
        Ok(())
    }

    fn frames(&mut self, e: &BytesStart<'_>) -> Result<(), ImportError> {
        if !self.sensors_seen {
            let message =
                "no `sensors` element before `frames`: the sensor labels must precede the frame data".into();
            return Err(self.err_here(None, "frames", message).into());
        }
        if self.slots.is_empty() {
            return Err(self.err_here(None, "sensors", "no sensor listed".into()).into());
        }
        self.frames_seen = true;
        if let Some(v) = self.attribute(e, "frames", "sensorCount")? {
            let n = self.slots.len();
            if v.trim().parse::<usize>().ok() != Some(n) {
                let message = format!("`{}`, but `sensors` lists {n}", excerpt(&v));
                return Err(self.err_here(None, "frames sensorCount", message).into());
            }
        }
        Ok(())
    }

    fn frame(&mut self, e: &BytesStart<'_>) -> Result<(), ImportError> {
        let kind = self.attribute(e, "frame", "type")?;
        if let Some(kind) = kind.filter(|k| k != "normal") {
            self.skipping = true;
            self.skipped_frames += 1;
            self.calibration_kind = Some(kind.clone());
            if self.skipped_types.len() < 8 && !self.skipped_types.contains(&kind) {
                self.skipped_types.push(excerpt(&kind).into_owned());
            }
            return Ok(());
        }
        let index = match self.attribute(e, "frame", "index")? {
            None => {
                return Err(self
                    .err_here(None, "frame index", "missing in a normal frame".into())
                    .into())
            }
            Some(v) => v.trim().parse::<i64>().map_err(|_| {
                self.err_here(
                    None,
                    "frame index",
                    format!("`{}` is not a whole number", excerpt(&v)),
                )
            })?,
        };
        let time_ms = match self.attribute(e, "frame", "time")? {
            None => return Err(self.err_here(Some(index), "frame time", "missing".into()).into()),
            Some(v) => {
                let t = v.trim().parse::<f64>().ok();
                t.filter(|t| (0.0..=MAX_TIME_MS).contains(t)).ok_or_else(|| {
                    let message = format!("`{}` is not a time in ms from 0 to {MAX_TIME_MS}", excerpt(&v));
                    self.err_here(Some(index), "frame time", message)
                })?
            }
        };
        if let Some((last_index, last_time)) = self.last {
            if index <= last_index {
                let message = format!("{index} does not follow {last_index}");
                return Err(self.err_here(Some(index), "frame index", message).into());
            }
            if time_ms < last_time {
                let message = format!("{time_ms} ms is before the previous frame's {last_time} ms");
                return Err(self.err_here(Some(index), "frame time", message).into());
            }
        }
        let first = *self.first_index.get_or_insert(index);
        let frame = ImuFrame {
            sequence: index.abs_diff(first),
            timestamp_ns: 1_000_000_000 + (time_ms * 1e6).round() as u64,
            subject_id: self.subject,
            ..Default::default()
        };
        self.current = Some(Current {
            index,
            time_ms,
            frame,
            orientation: false,
            free_acc: None,
            gyro: None,
            acc: None,
            segments: None,
            sensors: Vec::new(),
        });
        Ok(())
    }

    fn text(&mut self, t: &str, what: &str) -> Result<Step, ImportError> {
        match self.parent() {
            Some(
                Element::Orientation
                | Element::FreeAcc
                | Element::Gyro
                | Element::Acc
                | Element::SegmentOrientation,
            ) => {
                if self.text.len() + t.len() > MAX_VALUES_BYTES {
                    let field = self.value_name();
                    let message = format!("more than {MAX_VALUES_BYTES} bytes of values");
                    return Err(self.err_at(self.text_at, None, field, message).into());
                }
                self.text.push_str(t);
                Ok(Step::More)
            }
            None if !t.trim_ascii().is_empty() => {
                let message = if self.root_seen {
                    "text after the root element".into()
                } else {
                    "text before the root element: not an XML file".into()
                };
                Err(self.err_here(None, what, message).into())
            }
            _ => Ok(Step::More),
        }
    }

    fn value_name(&self) -> &'static str {
        self.parent().map_or("", name_of)
    }

    fn reference(&mut self) -> Result<Step, ImportError> {
        match self.parent() {
            Some(
                Element::Orientation
                | Element::FreeAcc
                | Element::Gyro
                | Element::Acc
                | Element::SegmentOrientation,
            ) => {
                let field = self.value_name();
                Err(self
                    .err_here(None, field, "an entity reference among the numbers".into())
                    .into())
            }
            None => Err(self
                .err_here(
                    None,
                    "text",
                    "an entity reference outside the root element".into(),
                )
                .into()),
            _ => Ok(Step::More),
        }
    }

    /// The input ended early (`how`): after complete frames the stream ends there, the
    /// unfinished frame dropped (a recording that was not closed); before any, an error.
    fn cut_short(&mut self, how: &str) -> Result<Step, ImportError> {
        if self.frames_read == 0 {
            return Err(self.err_here(None, "XML", format!("{how}: truncated")).into());
        }
        self.cut = Some(format!(
            "cut short at byte {} (line {}): {how}; the {} complete frames before it imported, \
             the unfinished one dropped",
            self.at.offset, self.at.line, self.frames_read
        ));
        self.stack.clear();
        self.current = None;
        self.done = true;
        Ok(Step::End)
    }

    fn eof(&mut self) -> Result<Step, ImportError> {
        if !self.stack.is_empty() {
            // The innermost element the reader follows.
            let open = self.stack.iter().rev().find(|e| **e != Element::Other);
            let name = name_of(*open.unwrap_or(&Element::Other));
            return self.cut_short(&format!("the file ends inside `{name}`"));
        }
        if !self.root_seen {
            return Err(self
                .err_here(None, "mvnx", "no root element: empty or not XML".into())
                .into());
        }
        self.done = true;
        Ok(Step::End)
    }

    fn end(&mut self) -> Result<Step, ImportError> {
        let Some(element) = self.stack.pop() else {
            return Err(self
                .err_here(None, "XML", "an end tag without its start".into())
                .into());
        };
        match element {
            Element::Sensors if self.slots.is_empty() => {
                Err(self.err_here(None, "sensors", "no sensor listed".into()).into())
            }
            Element::Orientation => {
                self.orientations()?;
                Ok(Step::More)
            }
            Element::FreeAcc => {
                let acc = self.vectors("sensorFreeAcceleration", MAX_FREE_ACC_M_S2, "m/s²")?;
                self.current.as_mut().expect("a normal frame is open").free_acc = Some(acc);
                Ok(Step::More)
            }
            Element::Gyro => {
                let gyro = self.vectors("sensorAngularVelocity", MAX_RATE_RAD_S, "rad/s")?;
                self.current.as_mut().expect("a normal frame is open").gyro = Some(gyro);
                Ok(Step::More)
            }
            Element::Acc => {
                let acc = self.vectors("sensorAcceleration", MAX_FREE_ACC_M_S2, "m/s²")?;
                self.current.as_mut().expect("a normal frame is open").acc = Some(acc);
                Ok(Step::More)
            }
            Element::SegmentOrientation => {
                self.segment_orientations()?;
                Ok(Step::More)
            }
            Element::Frame if self.skipping => {
                self.skipping = false;
                self.calibration_kind = None;
                Ok(Step::More)
            }
            Element::Frame => self.frame_end(),
            _ => Ok(Step::More),
        }
    }

    /// The numbers of the value element just read, `per` to a sensor.
    fn values(&self, per: usize, field: &str) -> Result<Vec<f64>, MvnxError> {
        let labels: Vec<&str> = self.slots.iter().map(|s| s.label.as_str()).collect();
        self.values_of(&labels, "sensors", per, field)
    }

    /// The numbers of the value element just read, `per` to each of `labels` (the
    /// `what` of the file).
    fn values_of(&self, labels: &[&str], what: &str, per: usize, field: &str) -> Result<Vec<f64>, MvnxError> {
        let n = labels.len() * per;
        let frame = self.current.as_ref().map(|c| c.index);
        let mut out = Vec::with_capacity(n);
        for (k, token) in self.text.split_ascii_whitespace().enumerate() {
            if k >= n {
                break;
            }
            let v = token.parse::<f64>().map_err(|_| {
                let message = format!(
                    "value {} ({} {}): `{}` is not a number",
                    k + 1,
                    labels[k / per],
                    component(per, k % per),
                    excerpt(token)
                );
                self.err_at(self.text_at, frame, field, message)
            })?;
            out.push(v);
        }
        let count = self.text.split_ascii_whitespace().count();
        if count != n {
            let message = format!(
                "{count} values, not {per} for each of the {} {what} ({n})",
                labels.len()
            );
            return Err(self.err_at(self.text_at, frame, field, message));
        }
        Ok(out)
    }

    fn orientations(&mut self) -> Result<(), ImportError> {
        let field = "sensorOrientation";
        let v = self.values(4, field)?;
        let at = self.text_at;
        let mut c = self.current.take().expect("a normal frame is open");
        let mut scratch = ImuFrame::default();
        for (k, slot) in self.slots.iter().enumerate() {
            let wxyz = [v[4 * k], v[4 * k + 1], v[4 * k + 2], v[4 * k + 3]];
            c.sensors.push(wxyz);
            // A shoulder sensor is checked like the others, on a frame thrown away.
            let (f, site) = match slot.site {
                Some(site) => (&mut c.frame, site),
                None => (&mut scratch, SensorSite::Waist),
            };
            match set_orientation(f, site, wxyz, World::ZUp) {
                Ok(true) => {}
                Ok(false) => self.missing_samples += 1,
                Err(e) => {
                    let message = format!("{} (values {}-{}): {e}", slot.label, 4 * k + 1, 4 * k + 4);
                    return Err(MvnxError {
                        file: self.file.clone(),
                        offset: at.offset,
                        line: at.line,
                        frame: Some(c.index),
                        field: field.into(),
                        message,
                    }
                    .into());
                }
            }
        }
        c.orientation = true;
        self.current = Some(c);
        Ok(())
    }

    /// The 3-vectors per sensor of the value element just read, each bounded by
    /// `limit` (`unit`) per axis; all three NaN is a missing value.
    fn vectors(&self, field: &str, limit: f64, unit: &str) -> Result<Vec<[f64; 3]>, MvnxError> {
        let v = self.values(3, field)?;
        let frame = self.current.as_ref().map(|c| c.index);
        let mut out = Vec::with_capacity(self.slots.len());
        for (k, slot) in self.slots.iter().enumerate() {
            let a = [v[3 * k], v[3 * k + 1], v[3 * k + 2]];
            let nan = a.iter().filter(|x| x.is_nan()).count();
            let bad = if nan != 0 && nan != 3 {
                Some("partly missing (NaN): give all three axes or none".to_string())
            } else {
                a.iter()
                    .position(|x| x.abs() > limit)
                    .map(|i| format!("{} is beyond ±{limit} {unit}", a[i]))
            };
            if let Some(message) = bad {
                let message = format!("{} (values {}-{}): {message}", slot.label, 3 * k + 1, 3 * k + 3);
                return Err(self.err_at(self.text_at, frame, field, message));
            }
            out.push(a);
        }
        Ok(out)
    }

    /// A frame's segment orientations: a normal frame's, or the `npose` frame's.
    fn segment_orientations(&mut self) -> Result<(), ImportError> {
        let field = "orientation";
        if self.segment_labels.is_empty() {
            // Without `segments` the values cannot be told apart: not read.
            return Ok(());
        }
        let labels: Vec<&str> = self.segment_labels.iter().map(String::as_str).collect();
        let v = self.values_of(&labels, "segments", 4, field)?;
        let frame = self.current.as_ref().map(|c| c.index);
        let mut out = Vec::with_capacity(labels.len());
        for (k, label) in labels.iter().enumerate() {
            let q = [v[4 * k], v[4 * k + 1], v[4 * k + 2], v[4 * k + 3]];
            let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !norm.is_finite() || (norm - 1.0).abs() > 1e-3 {
                let message = format!(
                    "segment {label} (values {}-{}): quaternion norm {norm} is not 1",
                    4 * k + 1,
                    4 * k + 4
                );
                return Err(self.err_at(self.text_at, frame, field, message).into());
            }
            out.push(q.map(|x| x / norm));
        }
        if self.current.is_none() {
            // The `npose` frame: the segments of our sensors upright.
            for slot in self.slots.iter().filter(|s| s.site.is_some()) {
                let Some(j) = labels.iter().position(|l| *l == slot.label) else {
                    continue;
                };
                let up = unit(out[j]) * Vector3::z();
                let tilt = up.z.clamp(-1.0, 1.0).acos();
                if tilt > MAX_NPOSE_TILT_RAD {
                    let message = format!(
                        "the `npose` calibration frame is not an N-pose: segment {} is tilted {:.0}° from \
                         upright (MVN's segments are upright in the N-pose; at most {:.0}°)",
                        slot.label,
                        tilt.to_degrees(),
                        MAX_NPOSE_TILT_RAD.to_degrees()
                    );
                    return Err(self.err_at(self.text_at, None, field, message).into());
                }
            }
        }
        match &mut self.current {
            Some(c) => c.segments = Some(out),
            None => self.npose = Some((out, self.text_at)),
        }
        Ok(())
    }

    /// Each sensor's mounting in its segment as this frame shows it (`R_segᵀ R_sensor`),
    /// summed over the first [`PREFETCH`] frames, then checked against the sum's mean:
    /// MVN applies one calibration to a whole trial.
    fn mountings(&mut self, c: &Current) {
        let Some(segments) = &c.segments else { return };
        if self.mounts.is_empty() {
            self.mounts = vec![None; self.slots.len()];
        }
        for (k, slot) in self.slots.iter().enumerate() {
            let Some(j) = self.segment_labels.iter().position(|l| *l == slot.label) else {
                continue;
            };
            let q = c.sensors[k];
            if slot.site.is_none() || q[0].is_nan() {
                continue;
            }
            let seg = unit(segments[j]);
            let mount = seg.inverse() * unit(q);
            let m = nalgebra::Vector4::new(mount.w, mount.i, mount.j, mount.k);
            match &mut self.mounts[k] {
                Some(sum) if self.mount_frames >= PREFETCH => {
                    let mean = sum.normalize();
                    let angle = 2.0 * mean.dot(&m).abs().min(1.0).acos();
                    if self.mount_spread.is_none_or(|(a, _)| angle > a) {
                        self.mount_spread = Some((angle, c.index));
                    }
                }
                Some(sum) => *sum += if sum.dot(&m) < 0.0 { -m } else { m },
                None => self.mounts[k] = Some(m),
            }
        }
        self.mount_frames += 1;
    }

    fn frame_end(&mut self) -> Result<Step, ImportError> {
        let c = self.current.take().expect("a normal frame is open");
        if !c.orientation {
            let message = "missing in a normal frame (export the MVNX with sensor data)".into();
            return Err(self.err_here(Some(c.index), "sensorOrientation", message).into());
        }
        self.last = Some((c.index, c.time_ms));
        self.mountings(&c);
        if let Some((angle, index)) = self.mount_spread.filter(|(a, _)| *a > MAX_MOUNT_SPREAD_RAD) {
            let message = format!(
                "segment and sensor orientations disagree: a sensor's mounting in its segment moves \
                 {:.1}° from the trial's (MVN applies one calibration to a trial; at most {:.0}°)",
                angle.to_degrees(),
                MAX_MOUNT_SPREAD_RAD.to_degrees()
            );
            return Err(self.err_here(Some(index), "orientation", message).into());
        }
        let mut f = c.frame;
        if let Some(gyro) = &c.gyro {
            self.frames_with_gyro += 1;
            for (_, i, g) in present(&self.slots, f.valid_mask, gyro) {
                let s = &mut f.samples[i];
                s.gyro_sensor = g.map(|x| x as f32);
                s.status &= !status::GYRO_DERIVED;
            }
        }
        if let (None, Some(acc)) = (&c.free_acc, &c.acc) {
            self.frames_with_acc += 1;
            for (k, i, a) in present(&self.slots, f.valid_mask, acc) {
                let free = unit(c.sensors[k]) * Vector3::from(*a) - Vector3::new(0.0, 0.0, STANDARD_GRAVITY);
                if free.amax() > MAX_FREE_ACC_M_S2 {
                    let message = format!(
                        "{}: free acceleration {:.0} m/s² (R·acc − g) is beyond ±{MAX_FREE_ACC_M_S2} m/s²",
                        self.slots[k].label,
                        free.amax()
                    );
                    return Err(self.err_here(Some(c.index), "sensorAcceleration", message).into());
                }
                let s = &mut f.samples[i];
                s.free_acc_world = [free.x as f32, free.y as f32, free.z as f32];
                s.status &= !status::NO_FREE_ACC;
            }
        }
        match &c.free_acc {
            Some(acc) => {
                for (_, i, a) in present(&self.slots, f.valid_mask, acc) {
                    let s = &mut f.samples[i];
                    s.free_acc_world = a.map(|x| x as f32);
                    s.status &= !status::NO_FREE_ACC;
                }
            }
            None if c.acc.is_some() => {}
            None => self.frames_without_free_acc += 1,
        }
        if f.valid_mask == 0 {
            return Ok(Step::More);
        }
        self.frames_read += 1;
        self.ready = Some((f, c.time_ms));
        Ok(Step::Frame)
    }
}

/// The XML name of `element`.
fn name_of(element: Element) -> &'static str {
    match element {
        Element::Mvnx => "mvnx",
        Element::Subject => "subject",
        Element::Sensors => "sensors",
        Element::Sensor => "sensor",
        Element::Frames => "frames",
        Element::Frame => "frame",
        Element::Orientation => "sensorOrientation",
        Element::FreeAcc => "sensorFreeAcceleration",
        Element::Gyro => "sensorAngularVelocity",
        Element::Acc => "sensorAcceleration",
        Element::Segments => "segments",
        Element::Segment => "segment",
        Element::SegmentOrientation => "orientation",
        Element::Other => "an element",
    }
}

/// The slots with a site of ours whose sample is in `valid_mask`, with their value of
/// `values` where it is given (not NaN): (slot, site index, value).
fn present<'a>(
    slots: &'a [Slot],
    valid_mask: u32,
    values: &'a [[f64; 3]],
) -> impl Iterator<Item = (usize, usize, &'a [f64; 3])> + 'a {
    slots
        .iter()
        .zip(values)
        .enumerate()
        .filter_map(move |(k, (slot, v))| {
            let i = slot.site? as usize;
            (valid_mask & (1 << i) != 0 && !v[0].is_nan()).then_some((k, i, v))
        })
}

/// `wxyz` (near unit) as a unit quaternion.
fn unit(wxyz: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]))
}

/// The name of component `i` of a value with `per` components.
fn component(per: usize, i: usize) -> &'static str {
    match (per, i) {
        (4, 0) => "q0",
        (4, 1) => "q1",
        (4, 2) => "q2",
        (4, _) => "q3",
        (_, 0) => "x",
        (_, 1) => "y",
        _ => "z",
    }
}

/// What one event amounted to.
enum Step {
    More,
    /// A normal frame, in `MvnxReader::ready`.
    Frame,
    End,
}

impl<R: Read> FrameStream for MvnxReader<R> {
    fn facts(&self) -> &StreamFacts {
        &self.facts
    }

    fn next_frame(&mut self) -> Result<Option<ImuFrame>, ImportError> {
        if let Some(f) = self.pending.pop_front() {
            return Ok(Some(f));
        }
        loop {
            match self.step()? {
                Step::More => {}
                Step::Frame => return Ok(self.ready.take().map(|(f, _)| f)),
                Step::End => return Ok(None),
            }
        }
    }

    /// MVN's calibration as the N-pose it stands for: each sensor's orientation
    /// `N_seg · M`, where `M` is its mounting in its segment (`R_segᵀ R_sensor`, the
    /// mean over the first [`PREFETCH`] frames) and `N_seg` its segment's orientation
    /// in the N-pose: the `npose` frame's, else upright facing x (MVN's segment
    /// frames are the global axes in the N-pose). `None` unless every sensor of ours
    /// has its segment's orientation in the frames.
    fn stated_n_pose(&self) -> Option<StatedNPose> {
        let mut sensors = Vec::new();
        for (k, slot) in self.slots.iter().enumerate() {
            let Some(site) = slot.site else { continue };
            let sum = self.mounts.get(k).copied().flatten()?;
            let m = sum.normalize();
            let mount = UnitQuaternion::from_quaternion(Quaternion::new(m[0], m[1], m[2], m[3]));
            let j = self.segment_labels.iter().position(|l| *l == slot.label)?;
            let n_pose = match &self.npose {
                Some((segments, _)) => unit(segments[j]),
                None => UnitQuaternion::identity(),
            };
            let q = n_pose * mount;
            sensors.push((site.name().to_string(), [q.w, q.i, q.j, q.k]));
        }
        let first = self.pending.front()?;
        Some(StatedNPose {
            timestamp_ns: first.timestamp_ns,
            source: format!(
                "MVN: mountings from the segment and sensor orientations, in {}",
                if self.npose.is_some() {
                    "the file's `npose` frame"
                } else {
                    "an N-pose with the segments upright (no `npose` frame)"
                }
            ),
            sensors,
            calibration_frames: self.skipped_types.clone(),
        })
    }

    fn notices(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.skipped_frames > 0 {
            out.push(format!(
                "{} calibration frames ({}) skipped: only `normal` frames carry motion",
                self.skipped_frames,
                self.skipped_types.join(", ")
            ));
        }
        let shoulders: Vec<&str> = self
            .slots
            .iter()
            .filter(|s| s.site.is_none() && mvn::SENSORS.contains(&s.label.as_str()))
            .map(|s| s.label.as_str())
            .collect();
        if !shoulders.is_empty() {
            out.push(format!(
                "sensors {} (on the shoulder blades) read and checked, and ignored: our model has no \
                 shoulder girdle, and a shoulder blade turns with the arm",
                shoulders.join(", ")
            ));
        }
        if self.slots.iter().any(|s| s.site == Some(SensorSite::Chest)) {
            out.push("T8 (sternum) is our chest sensor; MVN has no T3 sensor, and the chest measures the same trunk segment".into());
        }
        if !self.unknown_labels.is_empty() {
            out.push(format!(
                "sensors {} are none of MVN's 17 body sensors (props?): read, checked and ignored",
                self.unknown_labels.join(", ")
            ));
        }
        if let Some(cut) = &self.cut {
            out.push(cut.clone());
        }
        if self.missing_samples > 0 {
            out.push(format!(
                "{} samples with a NaN quaternion: missing",
                self.missing_samples
            ));
        }
        if self.frames_without_free_acc > 0 {
            out.push(format!(
                "{} frames without sensorFreeAcceleration: their free accelerations are zero",
                self.frames_without_free_acc
            ));
        }
        if self.frames_with_acc > 0 {
            out.push(format!(
                "{} frames without sensorFreeAcceleration: free accelerations from sensorAcceleration \
                 (sensor frame, gravity included): R·acc − (0, 0, {STANDARD_GRAVITY})",
                self.frames_with_acc
            ));
        }
        if self.frames_with_gyro < self.frames_read {
            out.push(format!(
                "{} frames without sensorAngularVelocity: angular rates derived from sensorOrientation",
                self.frames_read - self.frames_with_gyro
            ));
        }
        if let Some((angle, _)) = self.mount_spread {
            out.push(format!(
                "MVN's calibration: each sensor's mounting in its segment from the segment and sensor \
                 orientations (within {:.2}° over the trial)",
                angle.to_degrees()
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error_of(input: impl Read) -> String {
        match MvnxReader::new(input, "t.mvnx", 1, None) {
            Ok(_) => panic!("accepted"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn endless_input_is_refused_after_a_bounded_read() {
        let head = b"<mvnx version=\"4\"><subject frameRate=\"60\"><sensors><sensor label=\"Pelvis\"/></sensors><frames>";
        let text = head.as_slice().chain(std::io::repeat(b'7'));
        let e = error_of(text);
        assert!(
            e.starts_with(&format!("t.mvnx: byte {} (line 1): XML: more than", head.len())),
            "{e}"
        );
        let e = error_of(
            head.as_slice()
                .chain(b"<frame a=\"".as_slice())
                .chain(std::io::repeat(b'<')),
        );
        assert!(e.contains("more than 1048576 bytes in one tag"), "{e}");
        let e = error_of(std::io::repeat(b'<').take(10).chain(std::io::repeat(b'x')));
        assert!(e.contains("t.mvnx: byte "), "{e}");
        let e = error_of(head.as_slice().chain(std::io::repeat(b'\n')));
        assert!(e.contains("(line 1): XML: more than"), "{e}");
        let body = b"<a>".repeat(1000);
        let e = error_of(b"<mvnx>".as_slice().chain(body.as_slice()));
        assert!(e.contains("elements nested deeper than 32"), "{e}");
    }

    #[test]
    fn lines_and_offsets_count_what_the_parser_consumed() {
        let text = "<mvnx>\n<subject>\n\n<frames/>\n</subject></mvnx>";
        let e = error_of(text.as_bytes());
        let at = text.find("<frames/>").unwrap();
        assert_eq!(
            e,
            format!(
                "t.mvnx: byte {at} (line 4): frames: no `sensors` element before `frames`: the sensor \
                 labels must precede the frame data"
            )
        );
    }
}
