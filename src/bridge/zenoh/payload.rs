//! What crosses the Zenoh link: a proto type's bytes as they are in shared memory, the
//! Zenoh encoding naming the type and [`FORMAT_VERSION`], and an 8-byte attachment
//! with the sending bridge's per-key counter (the hop sequence), on the key
//! `ergostream/<site>/<subject>/<topic>[/<sender>]` (the sender: the sending bridge's
//! authenticated name, [`super::trust`]).

use ::zenoh::bytes::Encoding;
use ergostream_proto::{Message, FORMAT_VERSION};
use iceoryx2::prelude::ZeroCopySend;

/// The type's iceoryx2 name (`ergostream.ImuFrame.v1`).
pub fn type_name<T: Message>() -> &'static str {
    // SAFETY: only reads the name `#[type_name]` gave the type.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// The encoding schema a frame of `T` carries: `ergostream.ImuFrame.v1;format=4`.
pub fn schema<T: Message>() -> String {
    format!("{};format={FORMAT_VERSION}", type_name::<T>())
}

/// The Zenoh encoding of `T`'s frames: octet stream with [`schema`].
pub fn encoding<T: Message>() -> Encoding {
    Encoding::APPLICATION_OCTET_STREAM.with_schema(schema::<T>())
}

/// `value`'s bytes as they are in memory.
pub fn as_bytes<T: Message>(value: &T) -> &[u8] {
    // SAFETY: `T` is plain data without padding (the trait's contract), so all of its
    // `size_of` bytes are initialised.
    unsafe { std::slice::from_raw_parts((value as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

/// Why a received frame was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    #[error("carries `{found}`, this bridge reads `{expected}`: the two hosts run different ergostream wire formats (upgrade one)")]
    Schema { found: String, expected: String },
    #[error("{found} bytes, `{expected}` has {size}")]
    Size {
        found: usize,
        expected: &'static str,
        size: usize,
    },
    #[error("no 8-byte hop sequence attached")]
    NoHopSequence,
    #[error("key names subject {key}, the frame subject {frame}")]
    Subject { key: u32, frame: u32 },
    #[error("not a key of ours (ergostream/<site>/<subject>/<topic>[/<sender>])")]
    Key,
}

/// Checks an arrival's encoding against `expected` (from [`encoding`]).
pub fn check_encoding(found: &Encoding, expected: &Encoding) -> Result<(), Refusal> {
    if found == expected {
        return Ok(());
    }
    Err(Refusal::Schema {
        found: found.to_string(),
        expected: expected.to_string(),
    })
}

/// A `T` from exactly `size_of::<T>()` bytes.
pub fn from_bytes<T: Message>(bytes: &[u8]) -> Result<T, Refusal> {
    if bytes.len() != std::mem::size_of::<T>() {
        return Err(Refusal::Size {
            found: bytes.len(),
            expected: type_name::<T>(),
            size: std::mem::size_of::<T>(),
        });
    }
    // SAFETY: the length is `T`'s size and every byte pattern is a `T` (the trait's
    // contract); the read makes no alignment assumption.
    Ok(unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) })
}

/// The hop sequence from an attachment.
pub fn hop_sequence(attachment: Option<&[u8]>) -> Result<u64, Refusal> {
    attachment
        .and_then(|a| <[u8; 8]>::try_from(a).ok())
        .map(u64::from_le_bytes)
        .ok_or(Refusal::NoHopSequence)
}

/// What a key `ergostream/<site>/<subject>/<topic>[/<sender>]` names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KeyParts<'a> {
    /// `None`: the subject chunk is not a number.
    pub subject: Option<u32>,
    /// The last chunk of a five-chunk key.
    pub sender: Option<&'a str>,
}

/// The parts of a key of ours; [`Refusal::Key`] for any other shape.
pub fn key_parts(key: &str) -> Result<KeyParts<'_>, Refusal> {
    let mut chunks = key.split('/');
    let (Some("ergostream"), Some(_site), Some(subject), Some(_topic)) =
        (chunks.next(), chunks.next(), chunks.next(), chunks.next())
    else {
        return Err(Refusal::Key);
    };
    let sender = chunks.next();
    if chunks.next().is_some() {
        return Err(Refusal::Key);
    }
    Ok(KeyParts {
        subject: subject.parse().ok(),
        sender,
    })
}

/// The subject id of a key of ours.
pub fn key_subject(key: &str) -> Option<u32> {
    key_parts(key).ok()?.subject
}

#[cfg(test)]
mod tests {
    use super::*;
    use ergostream_proto::{
        AlertEvent, Control, CumulativeLoad, HandLoad, ImuFrame, JointFrame, LoadFrame, TruthFrame,
    };

    fn round_trip<T: Message + PartialEq>(value: T) {
        let bytes = as_bytes(&value).to_vec();
        assert_eq!(from_bytes::<T>(&bytes).unwrap(), value);
        // Misaligned input reads the same.
        let mut shifted = vec![0u8; bytes.len() + 1];
        shifted[1..].copy_from_slice(&bytes);
        assert_eq!(from_bytes::<T>(&shifted[1..]).unwrap(), value);
        assert!(matches!(from_bytes::<T>(&bytes[1..]), Err(Refusal::Size { .. })));
    }

    #[test]
    fn every_topic_round_trips() {
        let mut imu = ImuFrame {
            sequence: 41,
            timestamp_ns: 7,
            subject_id: 3,
            valid_mask: 0xffff,
            ..Default::default()
        };
        imu.samples[15].orientation_wxyz = [0.5, -0.5, 0.5, 0.5];
        round_trip(imu);
        round_trip(TruthFrame {
            sequence: 2,
            subject_id: 9,
            ..Default::default()
        });
        round_trip(JointFrame {
            sequence: 3,
            subject_id: 4,
            delay_ns: 11,
            ..Default::default()
        });
        round_trip(LoadFrame {
            sequence: 5,
            subject_id: 1,
            l5s1_compression_n: 2500.5,
            ..Default::default()
        });
        round_trip(AlertEvent {
            sequence: 5,
            subject_id: 1,
            peak: 3.0,
            ..Default::default()
        });
        round_trip(CumulativeLoad {
            frames: 10,
            subject_id: 2,
            ..Default::default()
        });
        round_trip(HandLoad {
            subject_id: 2,
            kg: 10.0,
            ..Default::default()
        });
        round_trip(Control {
            subject_id: 2,
            command: Control::CALIBRATE,
            ..Default::default()
        });
    }

    #[test]
    fn schema_names_type_and_format() {
        assert_eq!(
            schema::<ImuFrame>(),
            format!("ergostream.ImuFrame.v1;format={FORMAT_VERSION}")
        );
        assert_eq!(type_name::<JointFrame>(), "ergostream.JointFrame.v2");
        assert!(encoding::<LoadFrame>()
            .to_string()
            .ends_with(&schema::<LoadFrame>()));
    }

    #[test]
    fn a_foreign_encoding_is_refused() {
        let expected = encoding::<ImuFrame>();
        assert!(check_encoding(&encoding::<ImuFrame>(), &expected).is_ok());
        let old = Encoding::APPLICATION_OCTET_STREAM.with_schema("ergostream.ImuFrame.v1;format=2");
        let e = check_encoding(&old, &expected).unwrap_err().to_string();
        assert!(e.contains("format=2"), "{e}");
        assert!(e.contains(&schema::<ImuFrame>()), "{e}");
        assert!(check_encoding(&Encoding::APPLICATION_OCTET_STREAM, &expected).is_err());
        assert!(check_encoding(&encoding::<JointFrame>(), &expected).is_err());
    }

    #[test]
    fn hop_sequences_and_keys() {
        assert_eq!(hop_sequence(Some(&7u64.to_le_bytes())), Ok(7));
        assert_eq!(hop_sequence(Some(&[1, 2, 3])), Err(Refusal::NoHopSequence));
        assert_eq!(hop_sequence(None), Err(Refusal::NoHopSequence));
        assert_eq!(key_subject("ergostream/plant/17/imu"), Some(17));
        assert_eq!(key_subject("ergostream/plant/17/imu/floor1"), Some(17));
        assert_eq!(key_subject("ergostream/plant/x/imu"), None);
        assert_eq!(key_subject("imu"), None);
        assert_eq!(
            key_parts("ergostream/plant/3/imu/floor-1"),
            Ok(KeyParts {
                subject: Some(3),
                sender: Some("floor-1")
            })
        );
        assert_eq!(key_parts("ergostream/plant/3/imu").unwrap().sender, None);
        assert_eq!(key_parts("ergostream/plant/3/imu/a/b"), Err(Refusal::Key));
        assert_eq!(key_parts("other/plant/3/imu"), Err(Refusal::Key));
    }
}
