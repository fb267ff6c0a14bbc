//! The band detector on arbitrary frames: the first bytes choose the frame size and
//! the band colours, the rest are the pixels (repeated to fill the frame). Finding
//! candidates, anywhere or in a region, and refining their centres must never panic,
//! and what they return must lie in the frame.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nalgebra::Point2;

use srs_track::config::Rgb;
use srs_track::track::colour::{find_candidates, find_candidates_in, refine_centre, ColourTable};
use srs_track::video::Frame;

fuzz_target!(|data: &[u8]| {
    if data.len() < 12 {
        return;
    }
    let width = 1 + (u32::from(data[0]) | (u32::from(data[1] & 1) << 8));
    let height = 1 + (u32::from(data[2]) | (u32::from(data[3] & 1) << 8));
    let colour = Rgb([data[4], data[5], data[6]]);
    let first = Rgb([data[7], data[8], data[9]]);
    let roi_seed = (data[10], data[11]);
    let pixels = &data[12..];
    let len = (width * height * 3) as usize;
    let bgr: Vec<u8> = if pixels.is_empty() {
        vec![0; len]
    } else {
        pixels.iter().copied().cycle().take(len).collect()
    };
    let frame = Frame { width, height, bgr };
    let table = ColourTable::new(&[colour, first]);
    let (w, h) = (f64::from(width), f64::from(height));
    let found = find_candidates(&frame, &table, 1.0, 1e9);
    let roi = (
        f64::from(roi_seed.0) - 20.0,
        f64::from(roi_seed.1) - 20.0,
        f64::from(roi_seed.0) * 2.0,
        f64::from(roi_seed.1) * 3.0,
    );
    let in_roi = find_candidates_in(&frame, &table, 1.0, 1e9, Some(roi));
    for c in found.iter().chain(&in_roi) {
        assert!(c.centre.x >= -0.5 && c.centre.x <= w && c.centre.y >= -0.5 && c.centre.y <= h);
        if let Some(r) = refine_centre(&frame, &table, c.class, c.centre, 8.0, 1) {
            assert!(r.centre.x.is_finite() && r.centre.y.is_finite());
        }
    }
    // A start outside the frame, or at a NaN, is not a panic either.
    let _ = refine_centre(&frame, &table, 1, Point2::new(-50.0, h + 50.0), 8.0, 1);
    let _ = refine_centre(&frame, &table, 1, Point2::new(f64::NAN, 0.0), 8.0, 1);
});
