//! Entry points for hostile bytes: each reader of outside input, taking the raw bytes
//! a file or stream could hold. The fuzz targets (`tests/fuzz`) call these, and so
//! does the test that replays their corpus, so a case found once stays fixed. None of
//! them may panic, hang or grow without bound, whatever the bytes; errors are the
//! expected outcome.

use std::path::Path;
use std::sync::OnceLock;

use ergostream_proto::ImuFrame;

use crate::ergo::format::SessionReader;
use crate::ingest::FrameCheck;
use crate::interchange::formats::{opensim, orientation_csv};
use crate::interchange::map::parse_map;
use crate::interchange::world::World;
use crate::model::Model;
use crate::service::ServiceConfig;

/// The sensor map every table target reads with: the OpenSense names of a full suit.
fn opensense_map() -> &'static [(String, ergostream_proto::SensorSite)] {
    static MAP: OnceLock<Vec<(String, ergostream_proto::SensorSite)>> = OnceLock::new();
    MAP.get_or_init(|| {
        ergostream_proto::SensorSite::ALL
            .iter()
            .map(|&s| (opensim::opensense_name(s).to_string(), s))
            .collect()
    })
}

/// A session file (`.ergo`): header, then every record to the end or the first damage.
pub fn session(bytes: &[u8]) {
    if let Ok(mut reader) = SessionReader::new(bytes, "fuzz.ergo") {
        while let Some(Ok(_)) = reader.next_record() {}
    }
}

/// A model file (TOML): parsed, checked and built; a model that builds gets one
/// Newton–Euler pass at rest.
pub fn model_toml(bytes: &[u8]) {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return;
    };
    if let Ok(model) = Model::from_toml(text, "fuzz.toml") {
        let state = crate::dynamics::State::new(&model);
        let mut data = crate::dynamics::Data::new(&model);
        let _ = crate::dynamics::rnea(&model, &mut data, &state);
    }
}

/// A stream of IMU frames as they arrive over shared memory (any bit pattern is a
/// frame: the wire type has only integers and floats), through the live frame check.
pub fn frame_check(bytes: &[u8]) {
    let mut check = FrameCheck::default();
    for chunk in bytes.chunks_exact(std::mem::size_of::<ImuFrame>()) {
        // SAFETY: `ImuFrame` is `repr(C)` of integers and floats only, for which every
        // bit pattern is a value; the read is unaligned and within `chunk`.
        let frame: ImuFrame = unsafe { std::ptr::read_unaligned(chunk.as_ptr().cast()) };
        let _ = check.check(&frame);
    }
}

/// A service configuration file (TOML), parsed and checked.
pub fn service_config(bytes: &[u8]) {
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = ServiceConfig::parse(text, Path::new("fuzz.toml"));
    }
}

/// An OpenSense orientation table (`.sto`), imported to frames.
pub fn sto(bytes: &[u8]) {
    let _ = opensim::read_orientations(bytes, "fuzz.sto", World::YUp, opensense_map(), 1, None);
}

/// An orientation CSV, imported to frames.
pub fn orientation_csv(bytes: &[u8]) {
    let _ = orientation_csv::read(bytes, "fuzz.csv", None, &[], 1, None);
}

/// A sensor map file (`--map`).
pub fn sensor_map(bytes: &[u8]) {
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = parse_map(text, "fuzz.map");
    }
}

/// Joint states for batch inverse dynamics (CSV), run on the paper's model.
pub fn dynamics_csv(bytes: &[u8]) {
    static MODEL: OnceLock<Model> = OnceLock::new();
    let model = MODEL.get_or_init(|| Model::preset("paper").expect("the paper preset builds"));
    let _ = crate::analysis::joint_states::run(model, bytes, std::io::sink(), 0.0, "fuzz.csv");
}

/// A sequence of MVN stream datagrams through the bridge's parser and reassembly (no
/// IPC). Bytes: one byte choosing the data (auto, trackers, segments), then records
/// of [time step, ms: u8][length: u16 big-endian][datagram]. Every character's
/// published sequence must strictly increase.
pub fn mvn_datagram(bytes: &[u8]) {
    use crate::bridge::mvn::{Bridge, DataChoice, Subjects};
    let Some((&choice, mut rest)) = bytes.split_first() else {
        return;
    };
    let data = [DataChoice::Auto, DataChoice::Trackers, DataChoice::Segments][usize::from(choice % 3)];
    let mut bridge = Bridge::new(&Subjects::Offset(1), data);
    let mut last = [None::<u64>; 256];
    let mut check = |bridge: &mut Bridge| {
        for r in bridge.ready() {
            let prev = &mut last[usize::from(r.character)];
            assert!(prev.is_none_or(|p| r.frame.sequence > p), "sequence went back");
            *prev = Some(r.frame.sequence);
        }
    };
    let mut now_ns = 1_000_000_000u64;
    while rest.len() >= 3 {
        let step_ms = u64::from(rest[0]);
        let len = usize::from(u16::from_be_bytes([rest[1], rest[2]])).min(rest.len() - 3);
        let (datagram, tail) = rest[3..].split_at(len);
        rest = tail;
        now_ns += step_ms * 1_000_000;
        bridge.tick(now_ns);
        bridge.datagram(datagram, now_ns, None);
        check(&mut bridge);
    }
    bridge.finish();
    check(&mut bridge);
    let _ = bridge.summary();
}

/// One Xsens MT Manager text export (a single sensor's file), read to its end.
pub fn xsens_mt(bytes: &[u8]) {
    crate::interchange::formats::per_sensor::read_bytes(
        &crate::interchange::formats::xsens_mt::VENDOR,
        bytes,
    );
}

/// One Movella DOT CSV export (a single sensor's file), read to its end.
pub fn movella_dot(bytes: &[u8]) {
    crate::interchange::formats::per_sensor::read_bytes(
        &crate::interchange::formats::movella_dot::VENDOR,
        bytes,
    );
}

/// An OpenSense IMU mappings file (`myIMUMappings.xml`, `--map`).
pub fn imu_mappings_xml(bytes: &[u8]) {
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = crate::interchange::parse_imu_mappings(text, "fuzz.xml");
    }
}

/// An MVNX file (Xsens MVN's XML export), every frame pulled.
pub fn mvnx(bytes: &[u8]) {
    use crate::interchange::FrameStream;
    if let Ok(mut reader) = crate::interchange::formats::mvnx::MvnxReader::new(bytes, "fuzz.mvnx", 1, None) {
        while let Ok(Some(_)) = reader.next_frame() {}
        let _ = reader.notices();
    }
}
