#![allow(missing_docs)] // criterion_group! generates undocumented items
//! Benchmarks of the tracker's body fit, its inner loop: one evaluation of the fit's
//! cost (every residual once) and one warm fit from the last frame's body, on bodies
//! and bands of the sidewinding sample (frames 20, 30, …, 170 of a tracked run).
//!
//! Run with `cargo bench --bench fit`. The whole job's speed is `--bench pipeline`.

use criterion::{criterion_group, criterion_main, Criterion};
use srs_track::calibration::calibrate;
use srs_track::config::{FloorLayout, RobotSpec};
use srs_track::track::body::{BandObservation, BodyState, FitSettings};
use srs_track::track::Tracker;
use srs_track::video::FrameSource;
use std::path::Path;

type Cases = (Tracker, Vec<(BodyState, Vec<Option<BandObservation>>)>);

/// The tracker after the sample, and the followed body with the bands seen near it
/// on every tenth frame from frame 20.
fn cases() -> Cases {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("samples/sidewinding");
    let layout = FloorLayout::load(&dir.join("floor.toml")).expect("sample floor");
    let robot = RobotSpec::load(&dir.join("robot.toml")).expect("sample robot");
    let mut source = FrameSource::open(&dir.join("video.mp4")).expect("sample video");
    let mut tracker: Option<Tracker> = None;
    let mut cases = Vec::new();
    let mut index = 0;
    while let Some(frame) = source.next_frame().expect("decodes") {
        let t = tracker.get_or_insert_with(|| {
            let calibration = calibrate(&frame, &layout).expect("calibrates");
            Tracker::new(&robot, &calibration, layout.units.metres()).expect("tracker")
        });
        if index >= 20 && index % 10 == 0 {
            if let Some(state) = t.state().cloned() {
                let observed = t.observe(&frame, &state);
                cases.push((state, observed));
            }
        }
        t.process(&frame, index, index as f64 / 30.0);
        index += 1;
    }
    (tracker.expect("a frame"), cases)
}

fn fit(c: &mut Criterion) {
    let (tracker, cases) = cases();
    let model = tracker.model();
    let settings = FitSettings::default();
    let mut group = c.benchmark_group("body_fit");
    group.sample_size(20);
    group.bench_function("cost, every case once", |b| {
        b.iter(|| {
            cases
                .iter()
                .map(|(state, observed)| model.cost(state, observed, &settings))
                .sum::<f64>()
        })
    });
    group.bench_function("warm fit, every case once", |b| {
        b.iter(|| {
            cases
                .iter()
                .map(|(state, observed)| model.fit(state, observed, &settings).rms_px)
                .sum::<f64>()
        })
    });
    group.finish();
}

criterion_group!(benches, fit);
criterion_main!(benches);
