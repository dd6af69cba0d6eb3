//! The `.ergo` session file: a header, then length-prefixed, CRC-checked records.
//!
//! Layout (little-endian):
//!
//! ```text
//! magic      8 bytes  "ERGOSESS"
//! header_len u32      bytes of the encoded header
//! header     ...      bincode 2 (standard config) of `Header`
//! header_crc u32      CRC-32 (IEEE) of the encoded header
//! records, each:
//!   len      u32      bytes of kind + payload
//!   kind     u8       1 IMU frame, 2 truth frame, 3 hand load, 4 annotation, 5 alert,
//!                     6 stated N-pose
//!   payload  ...      bincode 2 (standard config) of the record's value
//!   crc      u32      CRC-32 of kind + payload
//! ```
//!
//! A reader stops at the first record that is cut short or fails its CRC or its
//! decoding, and says where (byte offset, record number); the records before it stay
//! usable.

use std::io::{Read, Write};

use ergostream_proto::{AlertEvent, HandLoad, ImuFrame, TruthFrame, FORMAT_VERSION, OLDEST_RECORD_VERSION};
use serde::{Deserialize, Serialize};

use crate::model::layout::{LayoutError, SensorLayout};

/// First bytes of every session file.
pub const MAGIC: &[u8; 8] = b"ERGOSESS";
/// Version of this container layout.
pub const SESSION_VERSION: u32 = 1;
/// No record is larger than this (a corrupted length must not allocate gigabytes).
pub const MAX_RECORD_BYTES: u32 = 1 << 20;

/// What a session is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub session_version: u32,
    /// `ergostream_proto::FORMAT_VERSION` of the writer; read from
    /// `OLDEST_RECORD_VERSION` on (the recorded types' layouts are unchanged since).
    pub proto_version: u32,
    pub subject_id: u32,
    /// The subject profile the frames belong to (`paper`, or height/mass/sex).
    pub subject_profile: String,
    /// The sensors the suit has, by name (`SensorSite::name`), in site order: all 16,
    /// or the subset of a smaller suit ([`Header::layout`]).
    pub sensor_layout: Vec<String>,
    /// Nominal frame rate, Hz.
    pub rate_hz: f64,
    /// Wall-clock start, ns since the Unix epoch.
    pub start_unix_ns: u64,
    /// Where the frames came from (`simulate --task ...`, a sensor host, an import).
    pub source: String,
}

impl Header {
    /// A header for frames at `rate_hz` (nominal rate, Hz).
    pub fn new(subject_id: u32, subject_profile: &str, source: &str, rate_hz: f64) -> Self {
        Header {
            session_version: SESSION_VERSION,
            proto_version: FORMAT_VERSION,
            subject_id,
            subject_profile: subject_profile.into(),
            sensor_layout: ergostream_proto::SensorSite::ALL
                .iter()
                .map(|s| s.name().to_string())
                .collect(),
            rate_hz,
            start_unix_ns: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64),
            source: source.into(),
        }
    }

    /// The header of a suit of `layout` instead of all 16 sensors.
    pub fn with_layout(mut self, layout: SensorLayout) -> Self {
        self.sensor_layout = layout.names().into_iter().map(String::from).collect();
        self
    }

    /// The suit's layout; an unknown sensor name, or one listed twice, is an error.
    pub fn layout(&self) -> Result<SensorLayout, LayoutError> {
        SensorLayout::from_names(&self.sensor_layout)
    }
}

/// A free-text mark at a sensor time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Annotation {
    pub timestamp_ns: u64,
    pub text: String,
}

/// The still N-pose the recording's own system calibrated the suit with, as the
/// sensors would have read it: per sensor (by [`SensorSite::name`](ergostream_proto::SensorSite::name)) its orientation,
/// sensor → world (w, x, y, z; the session's world, z up). A session carries at most
/// one; an import writes it before the first IMU frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatedNPose {
    /// Sensor time the calibration stands for, ns (the first frame's).
    pub timestamp_ns: u64,
    /// Where it came from, for the outputs (`MVN: segment and sensor orientations`).
    pub source: String,
    pub sensors: Vec<(String, [f64; 4])>,
    /// The recording's calibration frames, by kind (MVNX: `identity`, `npose`,
    /// `tpose`, ...), for `inspect`.
    pub calibration_frames: Vec<String>,
}

/// One record of a session.
#[derive(Debug, Clone, PartialEq)]
pub enum Record {
    Imu(Box<ImuFrame>),
    Truth(Box<TruthFrame>),
    HandLoad(HandLoad),
    Annotation(Annotation),
    Alert(AlertEvent),
    NPose(StatedNPose),
}

impl Record {
    fn kind(&self) -> u8 {
        match self {
            Record::Imu(_) => 1,
            Record::Truth(_) => 2,
            Record::HandLoad(_) => 3,
            Record::Annotation(_) => 4,
            Record::Alert(_) => 5,
            Record::NPose(_) => 6,
        }
    }
}

/// Why a session file cannot be read (further).
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("{file}: not a session file (no ERGOSESS magic)")]
    NotASession { file: String },
    #[error("{file}: header: {message}")]
    Header { file: String, message: String },
    #[error("{file}: session version {found} (this build reads {SESSION_VERSION})")]
    Version { file: String, found: u32 },
    #[error("{file}: records in wire format version {found} (this build reads {OLDEST_RECORD_VERSION} to {FORMAT_VERSION})")]
    ProtoVersion { file: String, found: u32 },
    #[error("{file}: record {record} at byte {offset}: {message} ({record} records before it are valid)")]
    Record {
        file: String,
        record: u64,
        offset: u64,
        message: String,
    },
    #[error("{file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
}

fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

/// Decoding claims at most a record's bytes: a string or list length inside a record
/// (a crafted file, its CRC right) is refused, not allocated.
fn decode_config() -> impl bincode::config::Config {
    config().with_limit::<{ MAX_RECORD_BYTES as usize }>()
}

/// Encodes one record (length, kind, payload, CRC) into `buf` (cleared first).
pub fn encode_record(record: &Record, buf: &mut Vec<u8>) -> std::io::Result<()> {
    buf.clear();
    buf.extend_from_slice(&[0; 4]);
    buf.push(record.kind());
    let encoded = match record {
        Record::Imu(f) => bincode::serde::encode_into_std_write(f.as_ref(), buf, config()),
        Record::Truth(f) => bincode::serde::encode_into_std_write(f.as_ref(), buf, config()),
        Record::HandLoad(h) => bincode::serde::encode_into_std_write(h, buf, config()),
        Record::Annotation(a) => bincode::serde::encode_into_std_write(a, buf, config()),
        Record::Alert(a) => bincode::serde::encode_into_std_write(a, buf, config()),
        Record::NPose(n) => bincode::serde::encode_into_std_write(n, buf, config()),
    };
    encoded.map_err(|e| std::io::Error::other(format!("encoding a record: {e}")))?;
    let len = (buf.len() - 4) as u32;
    buf[..4].copy_from_slice(&len.to_le_bytes());
    let crc = crc32fast::hash(&buf[4..]);
    buf.extend_from_slice(&crc.to_le_bytes());
    Ok(())
}

/// Writes a header and records; each record goes out whole (one `write_all`).
pub struct SessionWriter<W: Write> {
    out: W,
    buf: Vec<u8>,
    /// Bytes written so far (the end of the last whole record).
    pub bytes: u64,
    pub records: u64,
}

impl<W: Write> SessionWriter<W> {
    pub fn new(mut out: W, header: &Header) -> std::io::Result<Self> {
        let h = bincode::serde::encode_to_vec(header, config())
            .map_err(|e| std::io::Error::other(format!("encoding the header: {e}")))?;
        out.write_all(MAGIC)?;
        out.write_all(&(h.len() as u32).to_le_bytes())?;
        out.write_all(&h)?;
        out.write_all(&crc32fast::hash(&h).to_le_bytes())?;
        Ok(SessionWriter {
            out,
            buf: Vec::with_capacity(4096),
            bytes: (MAGIC.len() + 8 + h.len()) as u64,
            records: 0,
        })
    }

    pub fn write(&mut self, record: &Record) -> std::io::Result<()> {
        encode_record(record, &mut self.buf)?;
        self.out.write_all(&self.buf)?;
        self.bytes += self.buf.len() as u64;
        self.records += 1;
        Ok(())
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }

    pub fn into_inner(self) -> W {
        self.out
    }
}

/// Reads a session: the header at once, then records one by one.
pub struct SessionReader<R: Read> {
    input: R,
    file: String,
    pub header: Header,
    offset: u64,
    records: u64,
    failed: bool,
    buf: Vec<u8>,
}

fn read_full<R: Read>(input: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match input.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

impl<R: Read> SessionReader<R> {
    /// `file` names the input in errors.
    pub fn new(mut input: R, file: &str) -> Result<Self, SessionError> {
        let io = |source| SessionError::Io {
            file: file.into(),
            source,
        };
        let header_err = |message: String| SessionError::Header {
            file: file.into(),
            message,
        };
        let mut magic = [0u8; 12];
        let n = read_full(&mut input, &mut magic).map_err(io)?;
        if n < 12 || &magic[..8] != MAGIC {
            return Err(SessionError::NotASession { file: file.into() });
        }
        let len = u32::from_le_bytes([magic[8], magic[9], magic[10], magic[11]]);
        if len > MAX_RECORD_BYTES {
            return Err(header_err(format!("length {len} is not plausible")));
        }
        let mut h = vec![0u8; len as usize + 4];
        if read_full(&mut input, &mut h).map_err(io)? < h.len() {
            return Err(header_err("cut short".into()));
        }
        let (body, crc) = h.split_at(len as usize);
        if crc32fast::hash(body).to_le_bytes() != crc {
            return Err(header_err("CRC mismatch".into()));
        }
        let (header, _): (Header, _) = bincode::serde::decode_from_slice(body, decode_config())
            .map_err(|e| header_err(e.to_string()))?;
        if header.session_version != SESSION_VERSION {
            return Err(SessionError::Version {
                file: file.into(),
                found: header.session_version,
            });
        }
        if !(OLDEST_RECORD_VERSION..=FORMAT_VERSION).contains(&header.proto_version) {
            return Err(SessionError::ProtoVersion {
                file: file.into(),
                found: header.proto_version,
            });
        }
        if !(header.rate_hz.is_finite() && header.rate_hz > 0.0) {
            return Err(header_err(format!(
                "rate {} Hz is not a positive rate",
                header.rate_hz
            )));
        }
        if let Err(e) = header.layout() {
            return Err(header_err(format!("sensor layout: {e}")));
        }
        Ok(SessionReader {
            input,
            file: file.into(),
            header,
            offset: 12 + len as u64 + 4,
            records: 0,
            failed: false,
            buf: Vec::with_capacity(4096),
        })
    }

    /// Records read successfully so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// The next record; `None` at a clean end of file. After an error, `None`.
    pub fn next_record(&mut self) -> Option<Result<Record, SessionError>> {
        if self.failed {
            return None;
        }
        let r = self.read_one();
        match &r {
            Some(Ok(_)) => self.records += 1,
            Some(Err(_)) => self.failed = true,
            None => {}
        }
        r
    }

    fn read_one(&mut self) -> Option<Result<Record, SessionError>> {
        let at = self.offset;
        let fail = |s: &Self, message: String| SessionError::Record {
            file: s.file.clone(),
            record: s.records,
            offset: at,
            message,
        };
        let mut len = [0u8; 4];
        match read_full(&mut self.input, &mut len) {
            Ok(0) => return None,
            Ok(4) => {}
            Ok(n) => return Some(Err(fail(self, format!("cut short ({n} of 4 length bytes)")))),
            Err(e) => return Some(Err(fail(self, e.to_string()))),
        }
        let len = u32::from_le_bytes(len);
        if len == 0 || len > MAX_RECORD_BYTES {
            return Some(Err(fail(self, format!("length {len} is not plausible"))));
        }
        self.buf.resize(len as usize + 4, 0);
        let mut buf = std::mem::take(&mut self.buf);
        let got = read_full(&mut self.input, &mut buf);
        let result = match got {
            Err(e) => Err(fail(self, e.to_string())),
            Ok(n) if n < buf.len() => Err(fail(self, format!("cut short ({n} of {} bytes)", buf.len()))),
            Ok(_) => {
                let (body, crc) = buf.split_at(len as usize);
                if crc32fast::hash(body).to_le_bytes() != crc {
                    Err(fail(self, "CRC mismatch".into()))
                } else {
                    decode(body[0], &body[1..]).map_err(|m| fail(self, m))
                }
            }
        };
        self.buf = buf;
        if result.is_ok() {
            self.offset += 4 + len as u64 + 4;
        }
        Some(result)
    }
}

fn decode(kind: u8, payload: &[u8]) -> Result<Record, String> {
    fn de<T: serde::de::DeserializeOwned>(payload: &[u8]) -> Result<T, String> {
        let (v, used): (T, usize) =
            bincode::serde::decode_from_slice(payload, decode_config()).map_err(|e| e.to_string())?;
        if used != payload.len() {
            return Err(format!(
                "{} bytes left over after the record",
                payload.len() - used
            ));
        }
        Ok(v)
    }
    Ok(match kind {
        1 => Record::Imu(Box::new(de(payload)?)),
        2 => Record::Truth(Box::new(de(payload)?)),
        3 => Record::HandLoad(de(payload)?),
        4 => Record::Annotation(de(payload)?),
        5 => Record::Alert(de(payload)?),
        6 => Record::NPose(de(payload)?),
        k => return Err(format!("unknown record kind {k}")),
    })
}

/// Opens a session file.
pub fn open(
    path: &std::path::Path,
) -> Result<SessionReader<std::io::BufReader<std::fs::File>>, SessionError> {
    let file = path.display().to_string();
    let f = std::fs::File::open(path).map_err(|source| SessionError::Io {
        file: file.clone(),
        source,
    })?;
    SessionReader::new(std::io::BufReader::new(f), &file)
}
