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
use crate::interchange::{FrameStream, ImportError, StreamFacts, World, MAX_FREE_ACC_M_S2};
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
            Element::Sensor => self.sensor(e)?,
            Element::Frames => self.frames(e)?,
            Element::Frame => self.frame(e)?,
            Element::Orientation | Element::FreeAcc => {
                let c = self.current.as_ref().expect("a normal frame is open");
                let (given, name) = match element {
                    Element::Orientation => (c.orientation, "sensorOrientation"),
                    _ => (c.free_acc.is_some(), "sensorFreeAcceleration"),
                };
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
        });
        Ok(())
    }

    fn text(&mut self, t: &str, what: &str) -> Result<Step, ImportError> {
        match self.parent() {
            Some(Element::Orientation | Element::FreeAcc) => {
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
        match self.parent() {
            Some(Element::Orientation) => "sensorOrientation",
            _ => "sensorFreeAcceleration",
        }
    }

    fn reference(&mut self) -> Result<Step, ImportError> {
        match self.parent() {
            Some(Element::Orientation | Element::FreeAcc) => {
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
            let name = match open.unwrap_or(&Element::Other) {
                Element::Mvnx => "mvnx",
                Element::Subject => "subject",
                Element::Sensors => "sensors",
                Element::Sensor => "sensor",
                Element::Frames => "frames",
                Element::Frame => "frame",
                Element::Orientation => "sensorOrientation",
                Element::FreeAcc => "sensorFreeAcceleration",
                Element::Other => "an element",
            };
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
                self.free_accelerations()?;
                Ok(Step::More)
            }
            Element::Frame if self.skipping => {
                self.skipping = false;
                Ok(Step::More)
            }
            Element::Frame => self.frame_end(),
            _ => Ok(Step::More),
        }
    }

    /// The numbers of the value element just read, `per` to a sensor.
    fn values(&self, per: usize, field: &str) -> Result<Vec<f64>, MvnxError> {
        let n = self.slots.len() * per;
        let frame = self.current.as_ref().map(|c| c.index);
        let mut out = Vec::with_capacity(n);
        for (k, token) in self.text.split_ascii_whitespace().enumerate() {
            if k >= n {
                break;
            }
            let v = token.parse::<f64>().map_err(|_| {
                let slot = &self.slots[k / per];
                let message = format!(
                    "value {} ({} {}): `{}` is not a number",
                    k + 1,
                    slot.label,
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
                "{count} values, not {per} for each of the {} sensors ({n})",
                self.slots.len()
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

    fn free_accelerations(&mut self) -> Result<(), ImportError> {
        let field = "sensorFreeAcceleration";
        let v = self.values(3, field)?;
        let frame = self.current.as_ref().map(|c| c.index);
        let mut acc = Vec::with_capacity(self.slots.len());
        for (k, slot) in self.slots.iter().enumerate() {
            let a = [v[3 * k], v[3 * k + 1], v[3 * k + 2]];
            let nan = a.iter().filter(|x| x.is_nan()).count();
            let bad = if nan != 0 && nan != 3 {
                Some("partly missing (NaN): give all three axes or none".to_string())
            } else {
                a.iter()
                    .position(|x| x.abs() > MAX_FREE_ACC_M_S2)
                    .map(|i| format!("{} is beyond ±{MAX_FREE_ACC_M_S2} m/s²", a[i]))
            };
            if let Some(message) = bad {
                let message = format!("{} (values {}-{}): {message}", slot.label, 3 * k + 1, 3 * k + 3);
                return Err(self.err_at(self.text_at, frame, field, message).into());
            }
            acc.push(a);
        }
        self.current.as_mut().expect("a normal frame is open").free_acc = Some(acc);
        Ok(())
    }

    fn frame_end(&mut self) -> Result<Step, ImportError> {
        let c = self.current.take().expect("a normal frame is open");
        if !c.orientation {
            let message = "missing in a normal frame (export the MVNX with sensor data)".into();
            return Err(self.err_here(Some(c.index), "sensorOrientation", message).into());
        }
        self.last = Some((c.index, c.time_ms));
        let mut f = c.frame;
        match &c.free_acc {
            Some(acc) => {
                for (slot, a) in self.slots.iter().zip(acc) {
                    let Some(site) = slot.site else { continue };
                    let i = site as usize;
                    if f.valid_mask & (1 << i) == 0 || a[0].is_nan() {
                        continue;
                    }
                    let s = &mut f.samples[i];
                    s.free_acc_world = a.map(|x| x as f32);
                    s.status &= !status::NO_FREE_ACC;
                }
            }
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
        out.push("MVNX sensor data has no angular rates: derived from sensorOrientation".into());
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
