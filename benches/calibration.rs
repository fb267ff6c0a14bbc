#![allow(missing_docs)] // criterion_group! generates undocumented items
//! Benchmark of one floor calibration: the first frame of the sidewinding sample
//! (1280 × 720, 10 colour blocks, H.264), detection to camera.
//!
//! Run with `cargo bench --bench calibration`.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use srs_track::calibration::calibrate;
use srs_track::config::FloorLayout;
use srs_track::video::read_frame;

fn calibration(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("samples/sidewinding");
    let frame = read_frame(&root.join("video.mp4"), 0).expect("the sample decodes");
    let layout = FloorLayout::load(&root.join("floor.toml")).expect("the sample's floor.toml");
    c.bench_function("calibrate_colour_720p", |b| {
        b.iter(|| calibrate(&frame, &layout).expect("calibrates"))
    });
    let charuco = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/charuco");
    let photo = read_frame(&charuco.join("img_00.jpg"), 0).expect("the photo reads");
    let board = FloorLayout::load(&charuco.join("floor.toml")).expect("the board's floor.toml");
    c.bench_function("calibrate_aruco_640x480", |b| {
        b.iter(|| calibrate(&photo, &board).expect("calibrates"))
    });
}

criterion_group!(benches, calibration);
criterion_main!(benches);
