#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| ergostream::tools::fuzz::imu_mappings_xml(data));
