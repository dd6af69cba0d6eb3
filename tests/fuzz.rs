//! Replays the fuzz targets' committed corpus (tests/fuzz/corpus/<target>/) through the
//! same entry points the fuzzer calls, so every case it found stays fixed.

use std::path::PathBuf;

fn replay(target: &str, run: fn(&[u8])) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz/corpus")
        .join(target);
    let mut cases = 0;
    let mut failed = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.unwrap().path();
        let bytes = std::fs::read(&path).unwrap();
        if std::panic::catch_unwind(|| run(&bytes)).is_err() {
            failed.push(path.display().to_string());
        }
        cases += 1;
    }
    assert!(cases > 0, "{}: no corpus", dir.display());
    assert!(failed.is_empty(), "{target}: panicked on {failed:?}");
}

#[test]
fn session_corpus() {
    replay("session", ergostream::tools::fuzz::session);
}

#[test]
fn model_toml_corpus() {
    replay("model_toml", ergostream::tools::fuzz::model_toml);
}

#[test]
fn frame_check_corpus() {
    replay("frame_check", ergostream::tools::fuzz::frame_check);
}

#[test]
fn service_config_corpus() {
    replay("service_config", ergostream::tools::fuzz::service_config);
}

#[test]
fn sto_corpus() {
    replay("sto", ergostream::tools::fuzz::sto);
}

#[test]
fn orientation_csv_corpus() {
    replay("orientation_csv", ergostream::tools::fuzz::orientation_csv);
}

#[test]
fn sensor_map_corpus() {
    replay("sensor_map", ergostream::tools::fuzz::sensor_map);
}

#[test]
fn dynamics_csv_corpus() {
    replay("dynamics_csv", ergostream::tools::fuzz::dynamics_csv);
}

#[test]
fn mvn_datagram_corpus() {
    replay("mvn_datagram", ergostream::tools::fuzz::mvn_datagram);
}

#[test]
fn xsens_mt_corpus() {
    replay("xsens_mt", ergostream::tools::fuzz::xsens_mt);
}

#[test]
fn movella_dot_corpus() {
    replay("movella_dot", ergostream::tools::fuzz::movella_dot);
}

#[test]
fn imu_mappings_xml_corpus() {
    replay("imu_mappings_xml", ergostream::tools::fuzz::imu_mappings_xml);
}

#[test]
fn mvnx_corpus() {
    replay("mvnx", ergostream::tools::fuzz::mvnx);
}
