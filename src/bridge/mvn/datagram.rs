//! One datagram of the Xsens MVN real-time network stream, parsed without allocating.
//!
//! Written from Xsens' "MVN real-time network streaming protocol specification":
//! big-endian throughout, float32 values, a 24-byte header
//!
//! | bytes | field |
//! |---|---|
//! | 0–5 | ASCII `MXTP` and two ASCII digits: the message type |
//! | 6–9 | u32 sample counter |
//! | 10 | datagram counter: bit 7 set on the last datagram of a sample, low 7 bits its index |
//! | 11 | item count (items in this datagram) |
//! | 12–15 | u32 time code, ms |
//! | 16 | character id |
//! | 17, 18, 19 | numbers of body segments, props, finger segments |
//! | 20–21 | reserved |
//! | 22–23 | u16 payload size: bytes after the header |
//!
//! then `item count` items. The two message types read here:
//!
//! - type 02 (pose, quaternions), 32-byte items: i32 segment id (1-based), position x,
//!   y, z, quaternion re, i, j, k (segment → global; z up, right-handed). The
//!   specification says centimetres, real streams send metres; positions are not read
//!   (the pipeline takes orientations only), so neither unit is assumed;
//! - type 23 (per-tracker kinematics): i32 id of the segment the tracker is on,
//!   quaternion re, i, j, k (sensor → global), free acceleration x, y, z (m/s², global),
//!   then further fields. Public parsers disagree on this item's size (44 or 68
//!   bytes), so the item size is taken as payload size / item count, must be at least
//!   32 bytes, and only the first 32 bytes of each item are read.
//!
//! Every other two-digit type (01 Euler pose, 20 joint angles, 24 centre of mass, 25
//! time code string, ...) is a valid datagram whose payload is not read.

use std::fmt;

/// Bytes of the header.
pub const HEADER_LEN: usize = 24;
/// Bytes of each item read (segment id and seven float32).
pub const ITEM_READ_LEN: usize = 32;
/// Message type of the quaternion pose (segment orientations).
pub const TYPE_POSE_QUATERNION: u8 = 2;
/// Message type of the per-tracker (sensor) orientation and free acceleration.
pub const TYPE_TRACKER_KINEMATICS: u8 = 23;
/// Largest segment id accepted (the segment masks are 128 bits): 23 body segments,
/// props and finger segments stay well below.
pub const MAX_SEGMENT_ID: i32 = 127;
/// A quaternion whose norm is this far from 1 is not a rotation.
pub const UNIT_TOLERANCE: f32 = 1e-3;

/// The header of a datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// 0..=99, from the two ASCII digits.
    pub message_type: u8,
    pub sample_counter: u32,
    /// Index of this datagram within its sample (low 7 bits of byte 10).
    pub index: u8,
    /// Bit 7 of byte 10: the last datagram of its sample.
    pub last: bool,
    pub item_count: u8,
    /// Sender's time code, ms.
    pub time_code_ms: u32,
    pub character: u8,
    pub body_segments: u8,
    pub props: u8,
    pub finger_segments: u8,
    pub payload_size: u16,
}

/// One item of a type 02 or 23 datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Item {
    /// MVN segment id, 1-based.
    pub segment: i32,
    /// (re, i, j, k), unit: segment or sensor → global, z up.
    pub orientation_wxyz: [f32; 4],
    /// Free acceleration, global frame, m/s² (type 23 only).
    pub free_acc: Option<[f32; 3]>,
}

/// Why a datagram is garbage: the field and its byte offset in the datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DatagramError {
    TooShort {
        len: usize,
    },
    BadMagic {
        found: [u8; 4],
    },
    BadType {
        found: [u8; 2],
    },
    PayloadSize {
        declared: u16,
        present: usize,
    },
    ItemSize {
        message_type: u8,
        payload: u16,
        items: u8,
    },
    SegmentId {
        item: usize,
        offset: usize,
        id: i32,
        limit: i32,
    },
    SegmentTwice {
        item: usize,
        offset: usize,
        id: i32,
    },
    NonFinite {
        item: usize,
        offset: usize,
        field: &'static str,
    },
    NotUnit {
        item: usize,
        offset: usize,
        norm: f32,
    },
}

/// Kinds of [`DatagramError`], for counting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    TooShort,
    BadMagic,
    BadType,
    PayloadSize,
    ItemSize,
    SegmentId,
    SegmentTwice,
    NonFinite,
    NotUnit,
}

impl Reason {
    pub const ALL: [Reason; 9] = [
        Reason::TooShort,
        Reason::BadMagic,
        Reason::BadType,
        Reason::PayloadSize,
        Reason::ItemSize,
        Reason::SegmentId,
        Reason::SegmentTwice,
        Reason::NonFinite,
        Reason::NotUnit,
    ];

    /// The name counters and logs use.
    pub fn name(self) -> &'static str {
        match self {
            Reason::TooShort => "too_short",
            Reason::BadMagic => "bad_magic",
            Reason::BadType => "bad_type",
            Reason::PayloadSize => "payload_size",
            Reason::ItemSize => "item_size",
            Reason::SegmentId => "bad_segment_id",
            Reason::SegmentTwice => "segment_twice",
            Reason::NonFinite => "non_finite",
            Reason::NotUnit => "non_unit_quaternion",
        }
    }
}

impl DatagramError {
    pub fn reason(&self) -> Reason {
        match self {
            DatagramError::TooShort { .. } => Reason::TooShort,
            DatagramError::BadMagic { .. } => Reason::BadMagic,
            DatagramError::BadType { .. } => Reason::BadType,
            DatagramError::PayloadSize { .. } => Reason::PayloadSize,
            DatagramError::ItemSize { .. } => Reason::ItemSize,
            DatagramError::SegmentId { .. } => Reason::SegmentId,
            DatagramError::SegmentTwice { .. } => Reason::SegmentTwice,
            DatagramError::NonFinite { .. } => Reason::NonFinite,
            DatagramError::NotUnit { .. } => Reason::NotUnit,
        }
    }
}

impl fmt::Display for DatagramError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            DatagramError::TooShort { len } => {
                write!(f, "{len} bytes, shorter than the {HEADER_LEN}-byte header")
            }
            DatagramError::BadMagic { found } => {
                write!(
                    f,
                    "bytes 0-3 (magic): {:?}, not \"MXTP\"",
                    found.escape_ascii().to_string()
                )
            }
            DatagramError::BadType { found } => write!(
                f,
                "bytes 4-5 (message type): {:?}, not two ASCII digits",
                found.escape_ascii().to_string()
            ),
            DatagramError::PayloadSize { declared, present } => write!(
                f,
                "bytes 22-23 (payload size): {declared} bytes declared, {present} present after the header"
            ),
            DatagramError::ItemSize {
                message_type,
                payload,
                items,
            } => write!(
                f,
                "byte 11 (item count): {items} items of type {message_type:02} cannot share a \
                 {payload}-byte payload ({} bytes per item)",
                if message_type == TYPE_POSE_QUATERNION {
                    "exactly 32"
                } else {
                    "a whole number of at least 32"
                }
            ),
            DatagramError::SegmentId {
                item,
                offset,
                id,
                limit,
            } => write!(
                f,
                "item {item} at byte {offset} (segment id): {id}, not in 1..={limit}"
            ),
            DatagramError::SegmentTwice { item, offset, id } => write!(
                f,
                "item {item} at byte {offset} (segment id): segment {id} listed a second time"
            ),
            DatagramError::NonFinite { item, offset, field } => {
                write!(f, "item {item} at byte {offset} ({field}): not a finite number")
            }
            DatagramError::NotUnit { item, offset, norm } => write!(
                f,
                "item {item} at byte {offset} (quaternion): norm {norm}, not 1 within {UNIT_TOLERANCE}"
            ),
        }
    }
}

impl std::error::Error for DatagramError {}

/// A checked datagram: its header and, for types 02 and 23, its items (read on
/// demand from the borrowed bytes; [`parse`] already checked every one).
#[derive(Debug, Clone, Copy)]
pub struct Datagram<'a> {
    pub header: Header,
    payload: &'a [u8],
    item_size: usize,
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_be_bytes([b[at], b[at + 1]])
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn f32_at(b: &[u8], at: usize) -> f32 {
    f32::from_bits(u32_at(b, at))
}

/// Reads and checks one datagram: header, payload size, and for types 02 and 23 the
/// item size and every item (segment id in range and not repeated, finite values,
/// unit quaternion). Other message types are checked up to the payload size.
pub fn parse(bytes: &[u8]) -> Result<Datagram<'_>, DatagramError> {
    if bytes.len() < HEADER_LEN {
        return Err(DatagramError::TooShort { len: bytes.len() });
    }
    if &bytes[..4] != b"MXTP" {
        return Err(DatagramError::BadMagic {
            found: [bytes[0], bytes[1], bytes[2], bytes[3]],
        });
    }
    let (t0, t1) = (bytes[4], bytes[5]);
    if !t0.is_ascii_digit() || !t1.is_ascii_digit() {
        return Err(DatagramError::BadType { found: [t0, t1] });
    }
    let header = Header {
        message_type: (t0 - b'0') * 10 + (t1 - b'0'),
        sample_counter: u32_at(bytes, 6),
        index: bytes[10] & 0x7f,
        last: bytes[10] & 0x80 != 0,
        item_count: bytes[11],
        time_code_ms: u32_at(bytes, 12),
        character: bytes[16],
        body_segments: bytes[17],
        props: bytes[18],
        finger_segments: bytes[19],
        payload_size: u16_at(bytes, 22),
    };
    let payload = &bytes[HEADER_LEN..];
    if payload.len() != usize::from(header.payload_size) {
        return Err(DatagramError::PayloadSize {
            declared: header.payload_size,
            present: payload.len(),
        });
    }
    let mut d = Datagram {
        header,
        payload,
        item_size: 0,
    };
    if !d.has_items() {
        return Ok(d);
    }
    let items = usize::from(header.item_count);
    let item_size_error = DatagramError::ItemSize {
        message_type: header.message_type,
        payload: header.payload_size,
        items: header.item_count,
    };
    if items == 0 {
        return if payload.is_empty() {
            Ok(d)
        } else {
            Err(item_size_error)
        };
    }
    let size = payload.len() / items;
    let fits = payload.len().is_multiple_of(items)
        && if header.message_type == TYPE_POSE_QUATERNION {
            size == ITEM_READ_LEN
        } else {
            size >= ITEM_READ_LEN
        };
    if !fits {
        return Err(item_size_error);
    }
    d.item_size = size;
    let limit =
        (i32::from(header.body_segments) + i32::from(header.props) + i32::from(header.finger_segments))
            .clamp(23, MAX_SEGMENT_ID);
    let mut seen = 0u128;
    for item in 0..items {
        let at = item * size;
        let offset = HEADER_LEN + at;
        let raw = &payload[at..at + ITEM_READ_LEN];
        let id = u32_at(raw, 0) as i32;
        if !(1..=limit).contains(&id) {
            return Err(DatagramError::SegmentId {
                item,
                offset,
                id,
                limit,
            });
        }
        if seen & (1 << id) != 0 {
            return Err(DatagramError::SegmentTwice { item, offset, id });
        }
        seen |= 1 << id;
        let (q_at, other_at, other) = d.layout();
        for k in 0..7 {
            let field_at = 4 + 4 * k;
            if !f32_at(raw, field_at).is_finite() {
                let field = if (q_at..q_at + 16).contains(&field_at) {
                    "quaternion"
                } else {
                    debug_assert!((other_at..other_at + 12).contains(&field_at));
                    other
                };
                return Err(DatagramError::NonFinite {
                    item,
                    offset: offset + field_at,
                    field,
                });
            }
        }
        let norm = (0..4)
            .map(|k| f64::from(f32_at(raw, q_at + 4 * k)).powi(2))
            .sum::<f64>()
            .sqrt() as f32;
        if (norm - 1.0).abs() > UNIT_TOLERANCE {
            return Err(DatagramError::NotUnit {
                item,
                offset: offset + q_at,
                norm,
            });
        }
    }
    Ok(d)
}

impl<'a> Datagram<'a> {
    /// Whether this message type carries the items read here (02, 23).
    pub fn has_items(&self) -> bool {
        matches!(
            self.header.message_type,
            TYPE_POSE_QUATERNION | TYPE_TRACKER_KINEMATICS
        )
    }

    /// Offsets within an item of the quaternion and of the other vector, and that
    /// vector's name.
    fn layout(&self) -> (usize, usize, &'static str) {
        if self.header.message_type == TYPE_POSE_QUATERNION {
            (16, 4, "position")
        } else {
            (4, 20, "free acceleration")
        }
    }

    /// Bytes per item (0 for types without items read).
    pub fn item_size(&self) -> usize {
        self.item_size
    }

    /// The items (none for other message types).
    pub fn items(&self) -> impl Iterator<Item = Item> + 'a {
        let (q_at, other_at, _) = self.layout();
        let tracker = self.header.message_type == TYPE_TRACKER_KINEMATICS;
        let size = self.item_size.max(1);
        let payload = if self.item_size == 0 {
            &[][..]
        } else {
            self.payload
        };
        payload.chunks_exact(size).map(move |raw| {
            let q = |k: usize| f32_at(raw, q_at + 4 * k);
            let v = |k: usize| f32_at(raw, other_at + 4 * k);
            Item {
                segment: u32_at(raw, 0) as i32,
                orientation_wxyz: [q(0), q(1), q(2), q(3)],
                free_acc: tracker.then(|| [v(0), v(1), v(2)]),
            }
        })
    }
}

/// Writes a datagram header (for senders in tests and tools): `datagram` is the
/// datagram counter byte (index, bit 7 on the last).
#[allow(clippy::too_many_arguments)]
pub fn write_header(
    out: &mut [u8; HEADER_LEN],
    message_type: u8,
    sample_counter: u32,
    datagram: u8,
    item_count: u8,
    time_code_ms: u32,
    character: u8,
    payload_size: u16,
) {
    out[..4].copy_from_slice(b"MXTP");
    out[4] = b'0' + message_type / 10 % 10;
    out[5] = b'0' + message_type % 10;
    out[6..10].copy_from_slice(&sample_counter.to_be_bytes());
    out[10] = datagram;
    out[11] = item_count;
    out[12..16].copy_from_slice(&time_code_ms.to_be_bytes());
    out[16] = character;
    out[17] = 23;
    out[18] = 0;
    out[19] = 0;
    out[20] = 0;
    out[21] = 0;
    out[22..24].copy_from_slice(&payload_size.to_be_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracker_datagram(item_size: usize, items: &[(i32, [f32; 4], [f32; 3])]) -> Vec<u8> {
        let mut h = [0u8; HEADER_LEN];
        write_header(
            &mut h,
            23,
            7,
            0x80,
            items.len() as u8,
            1234,
            0,
            (items.len() * item_size) as u16,
        );
        let mut b = h.to_vec();
        for (id, q, a) in items {
            let start = b.len();
            b.extend_from_slice(&id.to_be_bytes());
            for v in q.iter().chain(a) {
                b.extend_from_slice(&v.to_be_bytes());
            }
            b.resize(start + item_size, 0xAB);
        }
        b
    }

    #[test]
    fn tracker_items_of_44_and_68_bytes_read_the_same() {
        let items = [
            (1, [1.0, 0.0, 0.0, 0.0], [0.5, -1.0, 2.0]),
            (5, [0.0, 0.6, 0.0, 0.8], [0.0; 3]),
        ];
        for size in [32, 44, 68] {
            let bytes = tracker_datagram(size, &items);
            let d = parse(&bytes).unwrap();
            assert_eq!(d.item_size(), size);
            assert_eq!(d.header.sample_counter, 7);
            assert!(d.header.last);
            let got: Vec<Item> = d.items().collect();
            assert_eq!(got.len(), 2);
            assert_eq!(got[1].segment, 5);
            assert_eq!(got[1].orientation_wxyz, [0.0, 0.6, 0.0, 0.8]);
            assert_eq!(got[0].free_acc, Some([0.5, -1.0, 2.0]));
        }
        assert_eq!(
            parse(&tracker_datagram(31, &items)).unwrap_err().reason(),
            Reason::ItemSize
        );
    }

    #[test]
    fn each_field_is_checked() {
        let good = tracker_datagram(44, &[(1, [1.0, 0.0, 0.0, 0.0], [0.0; 3])]);
        assert!(parse(&good).is_ok());
        let with = |f: &dyn Fn(&mut Vec<u8>)| {
            let mut b = good.clone();
            f(&mut b);
            parse(&b).unwrap_err()
        };
        assert_eq!(with(&|b| b.truncate(10)), DatagramError::TooShort { len: 10 });
        assert_eq!(with(&|b| b[0] = b'X').reason(), Reason::BadMagic);
        assert_eq!(with(&|b| b[5] = b'x').reason(), Reason::BadType);
        assert_eq!(
            with(&|b| b.push(0)),
            DatagramError::PayloadSize {
                declared: 44,
                present: 45
            }
        );
        assert_eq!(
            with(&|b| b[24..28].copy_from_slice(&0i32.to_be_bytes())),
            DatagramError::SegmentId {
                item: 0,
                offset: 24,
                id: 0,
                limit: 23
            }
        );
        assert_eq!(
            with(&|b| b[32..36].copy_from_slice(&f32::NAN.to_be_bytes())),
            DatagramError::NonFinite {
                item: 0,
                offset: 32,
                field: "quaternion"
            }
        );
        assert_eq!(
            with(&|b| b[44..48].copy_from_slice(&f32::INFINITY.to_be_bytes())),
            DatagramError::NonFinite {
                item: 0,
                offset: 44,
                field: "free acceleration"
            }
        );
        assert_eq!(
            with(&|b| b[28..32].copy_from_slice(&1.1f32.to_be_bytes())).reason(),
            Reason::NotUnit
        );
        let twice = tracker_datagram(44, &[(3, [1.0, 0.0, 0.0, 0.0], [0.0; 3]); 2]);
        assert_eq!(
            parse(&twice).unwrap_err(),
            DatagramError::SegmentTwice {
                item: 1,
                offset: 68,
                id: 3
            }
        );
        for e in [with(&|b| b[0] = 0), with(&|b| b[5] = 0xff), with(&|b| b.push(1))] {
            assert!(!e.to_string().is_empty());
        }
    }

    #[test]
    fn other_types_are_valid_without_items() {
        let mut h = [0u8; HEADER_LEN];
        write_header(&mut h, 25, 1, 0x80, 1, 0, 0, 12);
        let mut b = h.to_vec();
        b.extend_from_slice(b"12:00:00.000");
        let d = parse(&b).unwrap();
        assert_eq!(d.header.message_type, 25);
        assert!(!d.has_items());
        assert_eq!(d.items().count(), 0);
    }

    #[test]
    fn pose_items_are_exactly_32_bytes() {
        let mut h = [0u8; HEADER_LEN];
        write_header(&mut h, 2, 1, 0x80, 1, 0, 0, 32);
        let mut b = h.to_vec();
        b.extend_from_slice(&2i32.to_be_bytes());
        for v in [10.0f32, 20.0, 30.0, 0.0, 0.0, 0.0, 1.0] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        let d = parse(&b).unwrap();
        let it: Vec<Item> = d.items().collect();
        assert_eq!(it[0].segment, 2);
        assert_eq!(it[0].orientation_wxyz, [0.0, 0.0, 0.0, 1.0]);
        assert_eq!(it[0].free_acc, None);
        b[22..24].copy_from_slice(&44u16.to_be_bytes());
        b.extend_from_slice(&[0; 12]);
        assert_eq!(parse(&b).unwrap_err().reason(), Reason::ItemSize);
    }
}
