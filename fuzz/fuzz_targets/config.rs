//! The config parsers on arbitrary bytes: `floor.toml`, `robot.toml` and the batch
//! manifest must return a value or an error, never panic.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = srs_track::batch::parse_manifest(data, Path::new("fuzz/trials.csv"));
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = srs_track::config::FloorLayout::from_toml(text, Path::new("floor.toml"));
        let _ = srs_track::config::RobotSpec::from_toml(text, Path::new("robot.toml"));
    }
});
